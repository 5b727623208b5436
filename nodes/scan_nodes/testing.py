"""Pytest plugin for users' integration tests of the scanner's nodes (what launch_testing is to ROS).

Enable it with ``pytest_plugins = ["scan_nodes.testing"]`` in a top-level ``conftest.py``; where
``scan_nodes`` is installed it is also registered as the ``pytest11`` entry point
``scan_nodes.testing``, so the conftest line is optional there (both together register it once).

Fixtures (session-scoped, so tests and fixtures of any scope may use them):

- ``scanner_graph(scenario="section6", duration_s=0.1, params={"large_controller.u0_v": 10.0})``
  (or ``params_file=...``) spins that graph in-process in simulated time, records it to a
  temporary bag and returns the bag as :func:`scan_nodes.bag.load_bag` returns it
  (``run["/large/state"]["angle"]`` is a numpy column, ``run.path`` the bag).
- ``replay_into(bag, nodes, params=None)`` replays a bag (a ``scanner_graph`` result or a bag
  path) into ``nodes`` of the graph in lockstep and returns the
  :class:`~scan_nodes.sim.replay_into.ReplayComparison` of their outputs with the recorded ones.

Every run has its own rclpy context with discovery off and its own bag, so runs are
hermetic and tests may run in parallel processes. Deterministic: the same call records the
same values every time. This module imports ROS only when a fixture runs.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from scan_nodes.bag.reader import BagData
    from scan_nodes.sim.graph import GraphSpec
    from scan_nodes.sim.replay_into import ReplayComparison

DEFAULT_SCENARIO = "section6"

# Harmless deprecation warnings of a dependency's imports (the same filters as the project's pytest.ini).
_WARNING_FILTERS = (
    "ignore:module .sre_parse. is deprecated:DeprecationWarning",
    "ignore:module .sre_constants. is deprecated:DeprecationWarning",
)


def pytest_configure(config: pytest.Config) -> None:
    for line in _WARNING_FILTERS:
        config.addinivalue_line("filterwarnings", line)


def _resolve_run(
    scenario: str, duration_s: float | None, params: Mapping[str, Any] | None, params_file: str | Path | None,
    namespace: str | None = None,
) -> GraphSpec:
    """The run of a ``scanner_graph`` call, resolved and checked before anything starts (as ``./scanner sim`` does)."""
    from scan_nodes.sim.graph import format_value
    from scan_nodes.sim.run import resolve_run

    overrides = [f"{key}={format_value(value)}" for key, value in (params or {}).items()]
    files = () if params_file is None else (params_file,)
    return resolve_run(scenario=scenario, params_files=files, overrides=overrides, duration_s=duration_s, namespace=namespace).spec


class _Runs:
    """The bags this session's ``scanner_graph`` recorded, with the run each one came from."""

    def __init__(self, factory: pytest.TempPathFactory) -> None:
        self._factory = factory
        self._counter = itertools.count(1)

    def record(
        self,
        scenario: str = DEFAULT_SCENARIO,
        duration_s: float | None = None,
        params: Mapping[str, Any] | None = None,
        params_file: str | Path | None = None,
        namespace: str | None = None,
    ) -> BagData:
        from scan_nodes.bag import load_bag
        from scan_nodes.sim.inprocess import run_in_process

        spec = _resolve_run(scenario, duration_s, params, params_file, namespace)
        bag = self._factory.mktemp("scanner_graph") / f"{scenario}-{next(self._counter)}"
        summary = run_in_process(spec, str(bag))
        if summary.interrupted:
            raise KeyboardInterrupt(f"scanner_graph: the run of {scenario} was interrupted; bag so far at {bag}")
        return load_bag(bag)

    def replay(
        self,
        bag: BagData | str | Path,
        nodes: str | Iterable[str],
        params: Mapping[str, Any] | None = None,
        *,
        scenario: str | None = None,
        out_bag: str | Path | None = None,
    ) -> ReplayComparison:
        from scan_nodes.sim.graph import GraphError
        from scan_nodes.sim.replay_into import replay_into
        from scan_nodes.sim.run import recorded_run, resolve_run

        path = Path(bag) if isinstance(bag, str | Path) else bag.path
        if scenario is not None:
            spec = resolve_run(scenario).spec
        else:
            try:
                spec = recorded_run(path).spec
            except GraphError as exc:
                raise GraphError(f"replay_into: {exc}; pass scenario=NAME (or a parameter file) to say what it ran") from None
        return replay_into(path, nodes, spec, out_bag, params=params)


@pytest.fixture(scope="session")
def _scanner_runs(tmp_path_factory: pytest.TempPathFactory) -> _Runs:
    return _Runs(tmp_path_factory)


@pytest.fixture(scope="session")
def scanner_graph(_scanner_runs: _Runs) -> Callable[..., BagData]:
    """``scanner_graph(scenario="section6", duration_s=None, params=None, params_file=None, namespace=None) -> BagData``.

    Runs the scenario's graph in-process in simulated time (``duration_s``: default the
    scenario's; ``params``: ``{"node.param": value}`` changes; ``namespace``: every node and topic
    under it, ``run["/sc1/large/state"]``), records every topic to a new
    temporary bag and returns it decoded (:func:`scan_nodes.bag.load_bag`).
    """
    return _scanner_runs.record


@pytest.fixture(scope="session")
def replay_into(_scanner_runs: _Runs) -> Callable[..., ReplayComparison]:
    """``replay_into(bag, nodes, params=None, *, scenario=None, out_bag=None) -> ReplayComparison``.

    Replays ``bag`` (a ``scanner_graph`` result, or the path of a bag of ``./scanner sim``) into
    ``nodes`` (``"large_controller"`` or several names) with ``params`` (``{"node.param": value}``,
    replayed nodes only) changed, and compares their outputs with the recorded ones
    (``.identical``; per topic ``comparison["/large/command"]``). ``scenario`` names the run a
    bag not recorded by ``scanner_graph`` came from.
    """
    return _scanner_runs.replay
