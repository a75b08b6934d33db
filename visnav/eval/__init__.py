"""Evaluation: episode records, metrics, statistics and tables."""
