"""Gymnasium wrappers that expose HDT sub-goals to other agents."""
