"""Design studies: parameter grids and Monte Carlo over the scanner's graph, run as Dask tasks.

``./scanner study STUDY`` reads a study file (:mod:`.spec`), checks it whole against the nodes
(:mod:`.check`), runs its points on a Dask cluster (:mod:`.distribute`, one point by
:mod:`.run`), writes each finished point to ``DIR/results.parquet`` (:mod:`.results`) and the
summary and plots (:mod:`.summary`). Layering: this package builds on core, bag, nodes, sim and
analysis; only the CLI imports it.
"""
