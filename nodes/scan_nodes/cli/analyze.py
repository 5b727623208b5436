"""``./scanner analyze BAG [--json FILE] [--plots DIR]``: tracking and scan metrics from a bag.

Reads only the bag, and never writes into it: a bag whose recorder was killed is analysed as
``./scanner bag repair`` would recover it, from a temporary copy outside the bag (a note on
stderr says so). Prints a summary; ``--json`` writes every metric with its definition and
the report figure it corresponds to; ``--plots`` writes the PNG figures; ``--definitions``
prints the definitions as a markdown table. A bag that cannot be read gives one line, exit 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

from scan_nodes.analysis.metrics import DEFAULT_STEADY_START_S
from scan_nodes.analysis.scan import DEFAULT_MIRROR_DISTANCE_M


def _json_ready(value: Any) -> Any:
    """Non-finite floats become null (JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scanner analyze", description=__doc__.splitlines()[0])
    parser.add_argument("bag", nargs="?", help="bag directory (or its .mcap file)")
    parser.add_argument("--json", metavar="FILE", help="write all metrics and their definitions as JSON")
    parser.add_argument("--plots", metavar="DIR", help="write the PNG figures into DIR")
    parser.add_argument("--steady-start", type=float, default=DEFAULT_STEADY_START_S, metavar="S",
                        help=f"start of the steady window in s (default {DEFAULT_STEADY_START_S})")
    parser.add_argument("--mirror-distance", type=float, default=DEFAULT_MIRROR_DISTANCE_M, metavar="M",
                        help=f"distance e between the mirror axes for the ideal pattern, m (default {DEFAULT_MIRROR_DISTANCE_M})")
    parser.add_argument("--definitions", action="store_true", help="print the metric definitions (markdown) and exit")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from scan_nodes.analysis.report import analyze_run, definitions_markdown, format_summary
    from scan_nodes.analysis.runs import run_from_bag
    from scan_nodes.bag import BagError, recovered_copy

    if args.definitions:
        print(definitions_markdown())
        return 0
    if not args.bag:
        print("scanner analyze: a BAG is required", file=sys.stderr)
        return 2
    if not args.steady_start >= 0.0:
        print(f"scanner analyze: --steady-start must be >= 0 s, got {args.steady_start}", file=sys.stderr)
        return 2
    try:
        with recovered_copy(args.bag) as (readable, repair):
            if repair is not None:
                print(f"scanner analyze: bag {repair.bag_dir} is incomplete "
                      f"({'; '.join(repair.problems)}); analysing the {repair.total_recovered} "
                      "messages `./scanner bag repair` would recover (the bag is not changed)",
                      file=sys.stderr)
            run = dataclasses.replace(run_from_bag(readable), source=str(args.bag))
        result = analyze_run(run, plots_dir=args.plots, steady_start_s=args.steady_start,
                             mirror_distance_m=args.mirror_distance)
    except (BagError, OSError, ValueError, KeyError) as exc:
        print(f"scanner analyze: {exc}", file=sys.stderr)
        return 1
    print(format_summary(result))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(_json_ready(result), indent=2) + "\n")
        print(f"metrics written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
