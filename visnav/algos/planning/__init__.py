"""Internals of the classical planner: privileged maps (clearance grids, cost-to-go field) and
the compiled rollout kernels of the local planner. The public API is :mod:`visnav.algos.planner`."""
