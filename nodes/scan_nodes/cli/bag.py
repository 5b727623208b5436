"""``./scanner bag``: bag tools.

- ``./scanner bag info BAG``: files, size, duration, start/end, messages, and each topic's
  type, count and serialization format (like ``ros2 bag info``). An incomplete bag (recorder
  killed) is repaired first, and the output says so.
- ``./scanner bag repair BAG``: only the repair, with its report.

BAG is the bag directory or its ``.mcap`` file. Errors print one line and exit with 2.
"""

from __future__ import annotations

import argparse
import sys

from scan_nodes.bag import BagError, bag_info, format_bag_info, repair_bag

EXIT_USAGE = 2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scanner bag", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True, metavar="{info,repair}")
    info = commands.add_parser("info", help="summary of a bag, like ros2 bag info")
    info.add_argument("bag", help="bag directory or its .mcap file")
    info.add_argument(
        "--no-repair", action="store_true", help="fail on an incomplete bag instead of repairing it"
    )
    repair = commands.add_parser("repair", help="recover a bag whose recorder was killed")
    repair.add_argument("bag", help="bag directory or its .mcap file")
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exit_request:  # --help (0) or a usage error (2)
        return int(exit_request.code or 0)
    try:
        if args.command == "info":
            print(format_bag_info(bag_info(args.bag, repair=not args.no_repair)))
        else:
            print(repair_bag(args.bag).summary())
    except BagError as err:
        print(f"scanner bag {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
