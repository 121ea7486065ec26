"""Hierarchical Decision Transformer."""
