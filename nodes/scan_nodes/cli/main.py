"""``./scanner``: the project's command line; each subcommand lives in its own module.

A subcommand module in this package exposes ``main(argv: list[str] | None) -> int``. Modules are
imported only when their subcommand runs, so ``./scanner --help`` stays fast.
"""

from __future__ import annotations

import importlib
import sys

# name -> (module under scan_nodes.cli, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("sim", "run a scenario of the node graph in simulated time, record it to an MCAP bag, analyse it"),
    "test": ("test", "run the whole test suite, or the tests at PATH (pytest)"),
    "check": ("check", "the checks CI runs before the tests: lint (ruff) and types (mypy), clean"),
    "solve": ("solve", "solve one time-optimal positioning problem and print the plan"),
    "bench": ("bench", "benchmarks: 'bench solver' (solve times), 'bench graph' (real-time factors)"),
    "replay": ("replay", "republish a recorded bag with /clock; --into NODE: replay it into graph nodes and compare"),
    "bag": ("bag", "bag tools: 'bag info BAG' (like ros2 bag info, with the CRC check), 'bag repair BAG', 'bag params BAG' (the stored run)"),
    "analyze": ("analyze", "tracking and scan metrics and plots from a recorded bag"),
    "reproduce": ("reproduce", "run the report's experiments and compare claim by claim"),
    "study": ("study", "design studies: a parameter grid and/or Monte Carlo over the graph, on Dask"),
    "dask": ("dask_command", "'dask scheduler' / 'dask worker ADDRESS' in the project's environment (study clusters)"),
}

# Commands that run for long: they handle SIGINT, SIGTERM and SIGHUP as events (scan_nodes.sim.signals)
# from their start, whatever the process inherited, and end with 128 + the signal.
LONG_COMMANDS = frozenset({"sim", "replay", "study", "reproduce", "bench"})


def usage() -> str:
    width = max(map(len, SUBCOMMANDS))
    lines = ["usage: ./scanner <subcommand> [options]", "", "subcommands:"]
    lines += [f"  {name:<{width}}  {text}" for name, (_, text) in SUBCOMMANDS.items()]
    lines += ["", "'./scanner <subcommand> --help' shows a subcommand's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(f"scanner: unknown subcommand {name!r}; choose one of {', '.join(SUBCOMMANDS)}", file=sys.stderr)
        return 2
    try:
        module = importlib.import_module(f"scan_nodes.cli.{SUBCOMMANDS[name][0]}")
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("scan_nodes.cli"):
            print(f"scanner: subcommand {name!r} is not available in this build", file=sys.stderr)
            return 2
        raise
    try:
        if name not in LONG_COMMANDS:
            return int(module.main(rest) or 0)
        from scan_nodes.sim.signals import stop_on_signals

        with stop_on_signals() as stop:
            code = int(module.main(rest) or 0)
        # A command reports "interrupted" as 130; the status names the signal (143 for SIGTERM).
        return stop.exit_code if stop.requested and code == 130 else code
    except KeyboardInterrupt:
        print("scanner: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our output went away (e.g. '| head'): not an error of ours.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
