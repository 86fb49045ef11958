"""Scripted planners compared in the benchmark and the baseline evaluation script."""
