"""Checks of a whole study, before any point runs.

:mod:`scan_nodes.study.spec` checks the file's structure; the rest is checked here through the
run description (:func:`scan_nodes.sim.run.resolve_run`), which checks every name and value
against the core's parameter table, as the nodes declare and build them:

- every study parameter must be a parameter of its node (an unknown name is an error with the
  nearest declared name);
- every value must be one the node accepts: each grid value once, and for each Monte Carlo
  parameter its smallest and largest drawn value (the nodes' ranges are intervals, so all
  values between pass too);
- every point's periods must fit the engine's step;
- with ``--engine core``, every point must give a closed-loop configuration, and every varied
  parameter must change it: a parameter the pure loop does not model (e.g. a plant's
  ``initial_angle_deg`` today) would otherwise give silently equal points.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from scan_nodes.sim.graph import GraphError, GraphSpec
from scan_nodes.study.base import nominal_value, resolve_base
from scan_nodes.study.errors import StudyError
from scan_nodes.study.spec import Point, Scalar, Study

ENGINES = ("core", "graph")


@dataclass(frozen=True)
class Plan:
    """A checked study: its points, the engine, and the fingerprint of both."""

    study: Study
    points: tuple[Point, ...]
    engine: str
    fingerprint: str
    base_duration_s: float


def _split(name: str) -> tuple[str, str]:
    node, _, param = name.partition(".")
    return node, param


class _Checker:
    def __init__(self, study: Study) -> None:
        self.study = study
        self.source = study.source

    def resolve(self, values: Mapping[str, Scalar], what: str) -> GraphSpec:
        overrides = Point(what, 0, {}, dict(values)).overrides(self.study.fixed)
        try:
            spec = resolve_base(self.study.base, overrides, self.study.duration_s, describe=False).spec
            spec.step_ns()
        except GraphError as exc:
            raise StudyError(f"{self.source}: {what}: {exc}") from None
        return spec


def _variants(study: Study, first: Mapping[str, Scalar], points: Sequence[Point]) -> list[tuple[str, str, dict[str, Scalar]]]:
    """(owner, what, values): the first point with one axis value or one drawn extreme changed."""
    out = []
    for axis in study.grid:
        for label, setting in zip(axis.labels[1:], axis.settings[1:], strict=True):
            out.append((f"grid.{axis.name}", f"grid.{axis.name} = {label}", {**first, **setting}))
    if study.monte_carlo:
        for name in study.monte_carlo.params:
            drawn = sorted({p.values[name] for p in points}, key=lambda v: (str(type(v)), v))
            extremes = drawn if study.monte_carlo.params[name].kind == "choice" else [drawn[0], drawn[-1]]
            for value in extremes:
                if value != first[name]:
                    out.append((f"monte_carlo.params.{name}", f"monte_carlo.params.{name} = {value}", {**first, name: value}))
    return out


def check_study(study: Study, engine: str = "core", *, allow_large: bool = False) -> Plan:
    """Check ``study`` completely and return its :class:`Plan`; raises :class:`StudyError`."""
    if engine not in ENGINES:
        raise StudyError(f"--engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    study.check_size(allow_large)
    checker = _Checker(study)
    # Every parameter of every node as the first grid point resolves them: the nominal values of
    # relative parameters (the base's value, or the node's default).
    first_grid = {k: v for axis in study.grid for k, v in axis.settings[0].items()}
    declared = checker.resolve(first_grid, "base").parameters
    nominal = {}
    for name in study.relative_parameters:
        node, param = _split(name)
        value = nominal_value(node, param, declared[node][param])
        if value is None:
            raise StudyError(f"{study.source}: monte_carlo.params.{name}: relative needs a numeric nominal value, "
                             f"the node holds {declared[node][param]!r}")
        nominal[name] = value
    points = study.points(nominal)
    first = dict(points[0].values)
    variants = _variants(study, first, points)
    for _, what, values in variants:
        checker.resolve(values, what)
    specs = [checker.resolve(p.values, f"point {p.id}") for p in points]
    base_duration = specs[0].duration_s
    if engine == "core":
        _check_core(study, first, variants, checker, points, specs)
    return Plan(study, tuple(points), engine, study.fingerprint(points, engine), base_duration)


def _check_core(study: Study, first: Mapping[str, Scalar], variants: Sequence[tuple[str, str, dict[str, Scalar]]],
                checker: _Checker, points: Sequence[Point], specs: Sequence[GraphSpec]) -> None:
    from scan_nodes.sim.reference import closedloop_config

    def config(spec: GraphSpec, what: str) -> Any:
        try:
            return closedloop_config(spec)
        except (ValueError, TypeError, KeyError) as exc:
            raise StudyError(f"{study.source}: {what}: the pure closed loop (--engine core) refuses it: {exc}") from None

    for point, spec in zip(points, specs, strict=True):
        config(spec, f"point {point.id}")
    reference = config(checker.resolve(first, "base"), "base")
    for owner, what, values in variants:
        if config(checker.resolve(values, what), what) == reference:
            raise StudyError(f"{study.source}: {owner}: {what} gives the same closed loop as the first point; "
                             "the pure loop (--engine core) does not model it: use --engine graph")
