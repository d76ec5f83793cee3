"""Batch experiments: independent, seeded kitting trials on the simulator and what is
computed from their stored results (datasets, introspection metrics)."""
