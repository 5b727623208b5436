"""Loaded once by the server the local cluster's workers are forked from: what a point needs.

A worker of the study's own ``LocalCluster`` is a process of its own. Started afresh (``spawn``,
Dask's default), each one imports distributed, numpy, numba, the analysis and the solver's kernels
before its first point: about 1.5 s of CPU per worker, again for every worker a nanny restarts.
:func:`scan_nodes.study.distribute.dask_client` has them forked instead from one
``multiprocessing`` forkserver (Dask's ``distributed.worker.multiprocessing-method``) that has
imported this module, so that work is done once per study. Nothing here starts a thread or
loads ROS: the points' graph engine imports rclpy in the worker itself, after the fork.
"""

from __future__ import annotations

import importlib

for _module in ("scan_nodes.study.run", "scan_nodes.analysis.report"):
    importlib.import_module(_module)
importlib.import_module("scan_nodes.core.timeoptimal").warm_up()
