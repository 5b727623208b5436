"""Analysis of recorded or simulated runs: tracking and scan metrics, plots, reproduction of the report."""
