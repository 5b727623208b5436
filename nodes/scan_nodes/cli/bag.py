"""``./scanner bag``: bag tools.

- ``./scanner bag info BAG``: files, size, duration, start/end, messages, and each topic's
  type, count and serialization format (like ``ros2 bag info``), and the integrity of the
  MCAP file (chunk, data-section and summary CRCs; a damaged chunk named by its offset).
  A bag that needs repair is shown as ``bag repair`` would leave it; nothing is written.
- ``./scanner bag repair BAG``: keep every chunk that verifies and rebuild what is missing
  or damaged (the originals are kept as ``*.orig``), with its report.
- ``./scanner bag params BAG``: the run the bag stores, as the ROS 2 parameter file the recorder
  was given (every parameter of every node); ``./scanner sim --params-file`` runs it again.

BAG is the bag directory or its ``.mcap`` file.  Exit status: 0 intact (info) or repaired /
nothing to repair (repair); 1 the bag needs repair (info); 2 an error, printed as one line.
"""

from __future__ import annotations

import argparse
import sys

from scan_nodes.bag import BagError, bag_info, format_bag_info, repair_bag

EXIT_OK = 0
EXIT_NEEDS_REPAIR = 1
EXIT_NOTHING_RECOVERED = 1  # bag repair that kept no message
EXIT_USAGE = 2
LABEL_WIDTH = 19  # as format_bag_info aligns its values


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scanner bag", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True, metavar="{info,repair,params}")
    info = commands.add_parser(
        "info", help="summary and integrity of a bag, like ros2 bag info (exit 1: needs repair)"
    )
    info.add_argument("bag", help="bag directory or its .mcap file")
    info.add_argument(
        "--no-repair", action="store_true",
        help="fail on a bag that needs repair instead of showing what a repair would recover",
    )
    repair = commands.add_parser(
        "repair", help="recover a damaged bag or one whose recorder was killed"
    )
    repair.add_argument("bag", help="bag directory or its .mcap file")
    params = commands.add_parser("params", help="print the run the bag stores (a ROS 2 parameter file)")
    params.add_argument("bag", help="bag directory")
    return parser


def run_lines(bag: str) -> list[str]:
    """What ``bag info`` shows of the run the bag stores: its name, description and sources."""
    from scan_nodes.sim.graph import RUN_NODE, GraphError
    from scan_nodes.sim.paramfile import ParamFileError, parse_param_yaml
    from scan_nodes.sim.run import stored_run

    try:
        run = parse_param_yaml(stored_run(bag), "stored run").get(RUN_NODE, {})
    except (GraphError, ParamFileError) as exc:
        return [f"{'Run:':<{LABEL_WIDTH}}none stored ({exc})"]
    lines = [f"{'Run:':<{LABEL_WIDTH}}{run.get('name', '?')}" + (f": {run['description']}" if run.get("description") else "")]
    lines += [f"{'':<{LABEL_WIDTH}}from {source}" for source in run.get("sources") or ()]
    lines.append(f"{'':<{LABEL_WIDTH}}('./scanner bag params BAG' prints every parameter)")
    return lines


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exit_request:  # --help (0) or a usage error (2)
        return int(exit_request.code or 0)
    try:
        if args.command == "info":
            info = bag_info(args.bag, repair=not args.no_repair)
            print(format_bag_info(info))
            print("\n".join(run_lines(args.bag)))
            return EXIT_OK if info["intact"] else EXIT_NEEDS_REPAIR
        if args.command == "params":
            from scan_nodes.sim.graph import GraphError
            from scan_nodes.sim.run import stored_run

            try:
                sys.stdout.write(stored_run(args.bag))
            except GraphError as err:
                print(f"scanner bag params: error: {err}", file=sys.stderr)
                return EXIT_USAGE
            return EXIT_OK
        report = repair_bag(args.bag)
        print(report.summary())
        if report.repaired and report.total_recovered == 0:
            # A "repair" that keeps no message is a failure, whatever was rewritten.
            print(f"scanner bag repair: recovered no message from {args.bag}", file=sys.stderr)
            return EXIT_NOTHING_RECOVERED
    except BagError as err:
        print(f"scanner bag {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
