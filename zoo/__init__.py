"""Comparison agents, configs, dataset makers and benchmarks."""
