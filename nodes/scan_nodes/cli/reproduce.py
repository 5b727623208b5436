"""``./scanner reproduce [--out DIR] [--quick]``: the report's experiments, claim by claim.

Runs the pure core (no ROS) and writes ``DIR/reproduction.md`` (the claim table with the counts
of claims within their tolerance, explained and outside, then the table of the 7.2 lead
readings), ``DIR/reproduction.json`` (a list of rows with keys claim, report, project, unit,
definition, difference, tolerance, within, status, explanation, evidence, ...) and the
phase-shift scan plots; prints the markdown, then the counts line again.
``--quick`` shortens the longer closed-loop runs; its numbers settle less.
Exit status 0 whatever the statuses (the table says which claims are outside and why).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scanner reproduce", description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="reproduction", metavar="DIR", help="output directory (default ./reproduction)")
    parser.add_argument("--quick", action="store_true", help="shorter closed-loop runs (for a fast check)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from scan_nodes.analysis.reproduce import counts_line, format_markdown, rows_json, run_reproduction
    from scan_nodes.sim.signals import stop_on_signals

    out = Path(args.out)
    started = time.perf_counter()
    with stop_on_signals() as stop:
        rows, extras = run_reproduction(quick=args.quick, out_dir=out, should_stop=lambda: stop.requested)
        # What is done is written, also when a signal stopped it between two groups of claims.
        text = format_markdown(rows, extras, quick=args.quick)
        if stop.requested:
            text = "**Interrupted: the claims below are those reproduced before the signal.**\n\n" + text
        (out / "reproduction.md").write_text(text)
        (out / "reproduction.json").write_text(json.dumps(rows_json(rows), indent=2) + "\n")
        print(text)
        print(counts_line(rows))
        print(f"written {out / 'reproduction.md'} and {out / 'reproduction.json'} in {time.perf_counter() - started:.1f} s"
              + (f" (interrupted by {stop.name})" if stop.requested else ""))
        return stop.exit_code


if __name__ == "__main__":
    sys.exit(main())
