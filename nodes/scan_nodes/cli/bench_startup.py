"""``./scanner bench startup``: the CPU each kind of process spends to start, and what it imports.

Every command, node of ``./scanner sim --processes``, study process and Dask worker starts a
fresh interpreter and imports its libraries again: most of the test suite's CPU. For each kind of
process this starts ``--repeat`` fresh interpreters (this one's environment) that do what the
process does before its work (a node: its module imported, its kernels warmed, its core object
built and stepped once), and prints the median user+sys CPU of one (the children's rusage) and
whether it imported numba and scipy.linalg (0.4 s and 0.2 s of those figures where it does).
``--json`` prints the rows (``process``, ``cpu_s``, ``numba``, ``scipy_linalg``).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys

# What each kind of process does before its work (it ends by printing which heavy modules it imported).
PROCESSES: dict[str, str] = {
    "plant node": "import scan_nodes.nodes.plant; from scan_nodes.core import stickslip; from scan_nodes.core.plant import PlantConfig; "
                  "stickslip.warm_up(); PlantConfig(period_s=1e-4).make_plant().step(1.0, 1e-4)",
    "controller node": "import scan_nodes.nodes.controller; from scan_nodes.core import controller as c; c.warm_up(); "
                       "c.TrackingController(c.ControllerConfig(control_period_s=1e-4)).step([0.0, 0.0, 0.0], 0.01)",
    "sensor node": "import scan_nodes.nodes.sensor; from scan_nodes.core.sensor import warm_up; warm_up()",
    "estimator node": "import scan_nodes.nodes.estimator; from scan_nodes.core import estimator as e; e.warm_up(); "
                      "e.KalmanEstimator(e.EstimatorConfig(period_s=1e-4))",
    "recorder node": "import scan_nodes.nodes.recorder",
    "demand node": "import scan_nodes.nodes.demand_generator",
    "geometry node": "import scan_nodes.nodes.scan_geometry",
    "--processes coordinator": "import scan_nodes.cli.sim, scan_nodes.sim.multiprocess; from scan_nodes.sim.run import resolve_run; "
                               "resolve_run(None, duration_s=0.1)",
    "analyze": "import scan_nodes.cli.analyze, scan_nodes.analysis.report",
    "study worker (before its points)": "from scan_nodes.study.distribute import _prepare_worker; _prepare_worker(False)",
}
_REPORT = "import sys; print(int('numba' in sys.modules), int('scipy.linalg' in sys.modules))"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="./scanner bench startup", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--repeat", type=_repeat_count, default=3, metavar="N", help="interpreters per process kind, 1-20 (default 3)")
    return parser


def _repeat_count(text: str) -> int:
    if not (text.isdigit() and 1 <= int(text) <= 20):
        raise argparse.ArgumentTypeError(f"must be a whole number from 1 to 20, got {text[:40]!r}")
    return int(text)


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def measure(code: str, repeat: int) -> tuple[float, bool, bool]:
    """Median CPU seconds of a fresh interpreter running ``code``, and whether it imported numba / scipy.linalg."""
    cpu: list[float] = []
    flags = "0 0"
    for _ in range(repeat):
        before = _children_cpu_s()
        done = subprocess.run([sys.executable, "-c", f"{code}\n{_REPORT}"], capture_output=True, text=True, check=False)
        cpu.append(_children_cpu_s() - before)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no output"])[-1]
            raise RuntimeError(f"the probe failed: {last}")
        flags = done.stdout.split("\n")[-2]
    numba, linalg = (part == "1" for part in flags.split())
    return statistics.median(cpu), numba, linalg


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    rows = []
    for process, code in PROCESSES.items():
        try:
            cpu_s, numba, linalg = measure(code, args.repeat)
        except RuntimeError as exc:
            print(f"scanner bench startup: {process}: {exc}", file=sys.stderr)
            return 1
        rows.append({"process": process, "cpu_s": round(cpu_s, 3), "numba": numba, "scipy_linalg": linalg})
        if not args.json:
            print(f"{process:34s} {cpu_s:6.2f} s CPU   numba {'yes' if numba else 'no ':3s}   scipy.linalg {'yes' if linalg else 'no'}",
                  flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))
    return 0
