"""Evaluation: the one evaluation loop (runner), episode records, metrics, statistics and tables."""
