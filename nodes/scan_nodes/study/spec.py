"""The study file and the points it stands for.

A study is a YAML file (or the name of one shipped in the package's share folder,
``share/scan_nodes/studies/<name>.yaml``)::

    description: u0 and the control period of section 6's loops   # one line, optional
    base: section6            # the run every point starts from: a scenario name (./scanner sim --list)
    duration_s: 2.0           # simulated time of each point (default: the base's)
    set:                      # optional: node.param values every point gets (as -p takes them)
      demand_generator.large.phase_shift_deg: 0.0
    grid:                     # every combination of the axes is a point
      large_controller.u0_v: [10, 20]          # an axis over one parameter
      friction:                                # a named axis: each value sets several parameters
        "on": {large_plant.friction_tc_nm: 0.1, small_plant.friction_tc_nm: 0.1}
        "off": {large_plant.friction_tc_nm: 0.0, small_plant.friction_tc_nm: 0.0}
    monte_carlo:              # N random points (with a grid: N for every grid point)
      samples: 100
      seed: 7
      params:
        large_plant.friction_tc_nm: {uniform: [0.05, 0.2]}
        small_plant.friction_tc_nm: {normal: [0.1, 0.02]}
        large_controller.output_rule: {choice: [bang, average]}
        large_plant.inertia_kg_m2: {uniform: [0.9, 1.1], relative: true}   # factors of the nominal value
        large_sensor.seed: {integers: [0, 2147483647]}    # a whole number in [lo, hi): noise seeds
    metrics: [scan.steady.rms_m]   # optional: what the summary plots (default: summary.DEFAULT_METRICS)
    threshold:                # optional: the first value of a grid axis from which a metric stays near a reference
      axis: encoder           # searched in file order (the coarsest design first)
      reference: {estimator: "true state"}   # the points of one axis' value the others are compared with
      within: 0.10            # relative: the statistic stays <= (1 + within) x the reference's
      metrics: [scan.steady.rms_m]
    report:                   # optional: the report's statements, set beside the study's figures
      - section: "5.1.2.2"
        claim: "u0 = 20 V, 1 ms, with friction: accuracy 0.0775 deg"
        printed: 0.0775
        metric: mirrors.small.peak_excess_deg
        where: {large_controller.u0_v: 20, friction: "on"}

Points are numbered in a fixed order (grid axes in file order, the last varying fastest, then
the Monte Carlo samples) and named by that number: ``g007`` (grid), ``m042`` (Monte Carlo),
``g007-m042`` (both). Sample ``s`` draws its values, in the file's order of ``params``, from
``numpy.random.default_rng([seed, s])``: the same values for every grid point (common random
numbers, so designs are compared under the same perturbations), whatever the order the points
run in, in any process. Everything here is checked before a point runs; what needs the nodes
themselves (declared names, allowed values) is checked by :mod:`scan_nodes.study.check`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from scan_nodes.sim.graph import NODE_NAMES, format_value
from scan_nodes.study.errors import StudyError

# More points than this need --yes: a typo in a grid (an extra axis, a long list) should not
# silently start hours of work.
POINT_LIMIT = 1000
DISTRIBUTIONS = ("uniform", "normal", "choice", "integers")
TOP_LEVEL_KEYS = ("description", "base", "duration_s", "set", "grid", "monte_carlo", "metrics", "report", "threshold")
THRESHOLD_KEYS = ("axis", "reference", "within", "metrics")
MONTE_CARLO_KEYS = ("samples", "seed", "params")
CLAIM_KEYS = ("section", "claim", "metric", "where", "printed")
# Columns of the results table that are not study parameters or metrics.
RESERVED_COLUMNS = ("id", "status", "error", "wall_s")
# The study sets these itself (or they name the node's identity, not a design choice).
FORBIDDEN_NODES = {"recorder": "the recorder's parameters are set by the study (bags go to DIR/bags/<id>/)"}
FORBIDDEN_PARAMETERS = {
    "use_sim_time": "every node runs in simulated time",
    "mirror": "a node's mirror is fixed by its name",
}
Scalar = bool | int | float | str


def _check_name(source: str, where: str, name: Any) -> str:
    """A study parameter name: ``node.param`` of a graph node, as ``-p`` takes it."""
    if not isinstance(name, str):
        raise StudyError(f"{source}: {where}: parameter names are node.param texts, got {name!r}")
    node, dot, param = name.partition(".")
    if not dot or not param:
        raise StudyError(f"{source}: {where}: {name!r} is not node.param (e.g. large_controller.u0_v)")
    if node not in NODE_NAMES:
        raise StudyError(f"{source}: {where}: {name!r}: unknown node {node!r}; the graph's nodes are {', '.join(NODE_NAMES)}")
    if node in FORBIDDEN_NODES:
        raise StudyError(f"{source}: {where}: {name!r} cannot be varied: {FORBIDDEN_NODES[node]}")
    if param in FORBIDDEN_PARAMETERS:
        raise StudyError(f"{source}: {where}: {name!r} cannot be varied: {FORBIDDEN_PARAMETERS[param]}")
    return name


def _is_scalar(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    return isinstance(value, (bool, int, str))


def _check_scalar(source: str, where: str, value: Any) -> Scalar:
    if not _is_scalar(value):
        raise StudyError(f"{source}: {where}: values are numbers, true/false or texts, got {value!r}")
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class Distribution:
    """How one Monte Carlo parameter is drawn."""

    kind: str  # one of DISTRIBUTIONS
    args: tuple[Scalar, ...]  # uniform: (lo, hi); normal: (mean, sd); choice: the options; integers: [lo, hi)
    relative: bool = False  # numbers are factors of the parameter's nominal value

    def draw(self, rng: np.random.Generator, nominal: float | None = None) -> Scalar:
        """One value (``nominal`` is required for a relative distribution)."""
        if self.kind == "choice":
            return self.args[int(rng.integers(len(self.args)))]
        if self.kind == "integers":
            return int(rng.integers(int(self.args[0]), int(self.args[1])))
        a, b = (float(x) for x in self.args)
        value = float(rng.uniform(a, b)) if self.kind == "uniform" else float(rng.normal(a, b))
        if self.relative:
            if nominal is None:
                raise StudyError("a relative distribution needs the parameter's nominal value")
            value *= nominal
        return value

    def describe(self) -> str:
        if self.kind == "choice":
            return "choice of " + ", ".join(format_value(v) for v in self.args)
        if self.kind == "integers":
            return f"a whole number in [{self.args[0]}, {self.args[1]})"
        a, b = self.args
        text = f"uniform in [{a:g}, {b:g}]" if self.kind == "uniform" else f"normal, mean {a:g}, sd {b:g}"
        return text + (" x nominal" if self.relative else "")


def _distribution(source: str, where: str, spec: Any) -> Distribution:
    if not isinstance(spec, Mapping):
        raise StudyError(f"{source}: {where}: give a distribution, e.g. {{uniform: [0.05, 0.2]}}, got {spec!r}")
    keys = set(spec) - {"relative"}
    if len(keys) != 1 or not keys <= set(DISTRIBUTIONS):
        raise StudyError(f"{source}: {where}: give exactly one of {', '.join(DISTRIBUTIONS)} (and optionally relative: true), "
                         f"got {', '.join(map(str, spec)) or 'nothing'}")
    kind = keys.pop()
    relative = spec.get("relative", False)
    if not isinstance(relative, bool):
        raise StudyError(f"{source}: {where}: relative is true or false, got {relative!r}")
    args = spec[kind]
    if not isinstance(args, list):
        raise StudyError(f"{source}: {where}: {kind} takes a list, got {args!r}")
    if kind == "choice":
        if relative:
            raise StudyError(f"{source}: {where}: relative applies to uniform and normal, not choice")
        if not args:
            raise StudyError(f"{source}: {where}: choice needs at least one option")
        options = tuple(_check_scalar(source, where, v) for v in args)
        if len(set(map(repr, options))) != len(options):
            raise StudyError(f"{source}: {where}: choice lists an option twice: {args!r}")
        return Distribution(kind, options)
    if kind == "integers":
        if relative:
            raise StudyError(f"{source}: {where}: relative applies to uniform and normal, not integers")
        if len(args) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in args) or not args[0] < args[1]:
            raise StudyError(f"{source}: {where}: integers takes two whole numbers [lo, hi) with lo < hi, got {args!r}")
        return Distribution(kind, (int(args[0]), int(args[1])))
    if len(args) != 2 or not all(_is_number(v) for v in args):
        pair = "[lo, hi]" if kind == "uniform" else "[mean, sd]"
        raise StudyError(f"{source}: {where}: {kind} takes two finite numbers {pair}, got {args!r}")
    a, b = float(args[0]), float(args[1])
    if kind == "uniform" and not a < b:
        raise StudyError(f"{source}: {where}: uniform needs lo < hi, got [{a:g}, {b:g}]")
    if kind == "normal" and not b > 0.0:
        raise StudyError(f"{source}: {where}: normal needs sd > 0, got {b:g}")
    return Distribution(kind, (a, b), relative)


@dataclass(frozen=True)
class Axis:
    """One grid axis: a parameter and its values, or a named axis whose values set several parameters."""

    name: str  # node.param, or the axis name
    named: bool
    labels: tuple[str, ...]  # one text per value (for a parameter axis: the value as -p text)
    settings: tuple[Mapping[str, Scalar], ...]  # per value: node.param -> value

    @property
    def parameters(self) -> tuple[str, ...]:
        return tuple(self.settings[0])

    def label_of(self, value: Any) -> str | None:
        """The label a ``where:`` entry means (a label text, or a value of a parameter axis)."""
        if self.named:
            text = value if isinstance(value, str) else format_value(value)
            return text if text in self.labels else None
        for label, setting in zip(self.labels, self.settings, strict=True):
            v = setting[self.name]
            if v == value and isinstance(v, bool) == isinstance(value, bool):
                return label
        return None


def _axis(source: str, name: Any, values: Any) -> Axis:
    where = f"grid.{name}"
    if isinstance(values, list):
        param = _check_name(source, "grid", name)
        if not values:
            raise StudyError(f"{source}: {where}: give at least one value")
        checked = [_check_scalar(source, where, v) for v in values]
        value_labels = tuple(format_value(v) for v in checked)
        if len(set(value_labels)) != len(value_labels):
            raise StudyError(f"{source}: {where}: a value is listed twice: {values!r}")
        return Axis(param, False, value_labels, tuple({param: v} for v in checked))
    if isinstance(values, Mapping):
        if not isinstance(name, str) or not name or "." in name or name in RESERVED_COLUMNS:
            raise StudyError(f"{source}: grid: a named axis needs a plain name without dots (not one of "
                             f"{', '.join(RESERVED_COLUMNS)}), got {name!r}")
        if not values:
            raise StudyError(f"{source}: {where}: give at least one value")
        labels: list[str] = []
        settings: list[dict[str, Scalar]] = []
        for label, setting in values.items():
            if isinstance(label, bool) or not isinstance(label, (str, int, float)):
                raise StudyError(f"{source}: {where}: value names are texts, got {label!r} "
                                 "(YAML reads on/off/yes/no as true/false: quote them)")
            text = label if isinstance(label, str) else format_value(label)
            if not isinstance(setting, Mapping) or not setting:
                raise StudyError(f"{source}: {where}.{text}: give the parameters it sets, e.g. {{large_controller.u0_v: 10}}")
            settings.append({_check_name(source, f"{where}.{text}", k): _check_scalar(source, f"{where}.{text}.{k}", v)
                             for k, v in setting.items()})
            labels.append(text)
        first = set(settings[0])
        for label, setting in zip(labels, settings, strict=True):
            if set(setting) != first:
                raise StudyError(f"{source}: {where}: every value must set the same parameters "
                                 f"({labels[0]} sets {', '.join(sorted(first))}; {label} sets {', '.join(sorted(setting))})")
        return Axis(name, True, tuple(labels), tuple(settings))
    raise StudyError(f"{source}: {where}: give a list of values, or a mapping from value names to parameters, got {values!r}")


@dataclass(frozen=True)
class MonteCarlo:
    samples: int
    seed: int
    params: Mapping[str, Distribution]


def _monte_carlo(source: str, spec: Any) -> MonteCarlo:
    if not isinstance(spec, Mapping):
        raise StudyError(f"{source}: monte_carlo: give samples, seed and params, got {spec!r}")
    unknown = sorted(set(map(str, spec)) - set(MONTE_CARLO_KEYS))
    if unknown:
        raise StudyError(f"{source}: monte_carlo: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(MONTE_CARLO_KEYS)}")
    samples, seed, params = spec.get("samples"), spec.get("seed"), spec.get("params")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise StudyError(f"{source}: monte_carlo.samples must be a whole number >= 1, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise StudyError(f"{source}: monte_carlo.seed must be a whole number >= 0, got {seed!r}")
    if not isinstance(params, Mapping) or not params:
        raise StudyError(f"{source}: monte_carlo.params: give node.param: {{distribution}} entries, got {params!r}")
    dists = {_check_name(source, "monte_carlo.params", k): _distribution(source, f"monte_carlo.params.{k}", v)
             for k, v in params.items()}
    return MonteCarlo(samples, seed, dists)


@dataclass(frozen=True)
class Claim:
    """A statement of the report, and the study's points and metric it is set beside."""

    section: str
    claim: str
    metric: str
    where: Mapping[str, Scalar] = field(default_factory=dict)
    printed: float | None = None


@dataclass(frozen=True)
class Threshold:
    """Where along ``axis`` each metric's median and 95 % quantile come within ``within`` of the reference's."""

    axis: str
    reference_axis: str
    reference_value: str
    within: float
    metrics: tuple[str, ...]


def _threshold(source: str, spec: Any, grid: Sequence[Axis]) -> Threshold:
    if not isinstance(spec, Mapping):
        raise StudyError(f"{source}: threshold: give axis, reference, within and metrics, got {spec!r}")
    unknown = sorted(set(map(str, spec)) - set(THRESHOLD_KEYS))
    if unknown:
        raise StudyError(f"{source}: threshold: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(THRESHOLD_KEYS)}")
    axes = {a.name: a for a in grid}
    axis = spec.get("axis")
    if axis not in axes:
        raise StudyError(f"{source}: threshold.axis must name a grid axis ({', '.join(axes) or 'the study has no grid'}), got {axis!r}")
    reference = spec.get("reference")
    if not isinstance(reference, Mapping) or len(reference) != 1:
        raise StudyError(f"{source}: threshold.reference maps one grid axis to its reference value, got {reference!r}")
    ((ref_axis, ref_value),) = reference.items()
    if ref_axis not in axes or ref_axis == axis:
        raise StudyError(f"{source}: threshold.reference must name a grid axis other than {axis}, got {ref_axis!r}")
    label = axes[ref_axis].label_of(ref_value)
    if label is None:
        raise StudyError(f"{source}: threshold.reference {ref_axis}: {ref_value!r} is not one of its values "
                         f"({', '.join(axes[ref_axis].labels)})")
    within = spec.get("within")
    if isinstance(within, bool) or not isinstance(within, (int, float)) or not (math.isfinite(within) and within >= 0.0):
        raise StudyError(f"{source}: threshold.within must be a number >= 0 (relative), got {within!r}")
    metrics = spec.get("metrics")
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) and m for m in metrics):
        raise StudyError(f"{source}: threshold.metrics: give a list of metric columns, e.g. [scan.steady.rms_m]")
    return Threshold(str(axis), str(ref_axis), label, float(within), tuple(metrics))


@dataclass(frozen=True)
class Point:
    """One run of the study: its id, its place in the plan and its parameter values."""

    id: str
    index: int
    labels: Mapping[str, str]  # named axis -> value name
    values: Mapping[str, Scalar]  # node.param -> value, every study parameter

    def overrides(self, fixed: Mapping[str, Scalar]) -> tuple[str, ...]:
        """The point as ``node.param=value`` texts (as ``-p`` takes them): the study's ``set`` first."""
        merged = {**fixed, **self.values}
        return tuple(f"{k}={format_value(v)}" for k, v in merged.items())


@dataclass(frozen=True)
class Study:
    """A checked study file (see the module docstring)."""

    name: str
    source: str
    description: str
    base: str
    duration_s: float | None
    fixed: Mapping[str, Scalar]
    grid: tuple[Axis, ...]
    monte_carlo: MonteCarlo | None
    metrics: tuple[str, ...] = ()
    claims: tuple[Claim, ...] = ()
    threshold: Threshold | None = None

    @property
    def grid_size(self) -> int:
        return math.prod(len(a.labels) for a in self.grid) if self.grid else 1

    @property
    def n_points(self) -> int:
        return self.grid_size * (self.monte_carlo.samples if self.monte_carlo else 1)

    @property
    def parameters(self) -> tuple[str, ...]:
        """Every varied ``node.param``, in file order: the parameter columns of the results."""
        names = [p for axis in self.grid for p in axis.parameters]
        return tuple(names + list(self.monte_carlo.params if self.monte_carlo else ()))

    @property
    def relative_parameters(self) -> tuple[str, ...]:
        return tuple(k for k, d in (self.monte_carlo.params.items() if self.monte_carlo else ()) if d.relative)

    def axis(self, name: str) -> Axis | None:
        return next((a for a in self.grid if a.name == name), None)

    def check_size(self, allow_large: bool) -> None:
        if self.n_points > POINT_LIMIT and not allow_large:
            raise StudyError(f"{self.source}: the study has {self.n_points} points, more than the limit of {POINT_LIMIT}; "
                             "--yes runs it anyway")

    def points(self, nominal: Mapping[str, float] | None = None) -> list[Point]:
        """Every point, in plan order. ``nominal`` gives the nominal value of each relative parameter."""
        nominal = dict(nominal or {})
        missing = [p for p in self.relative_parameters if not _is_number(nominal.get(p))]
        if missing:
            raise StudyError(f"{self.source}: relative distributions need the nominal value of {', '.join(missing)}")
        combos = list(itertools.product(*(range(len(a.labels)) for a in self.grid)))
        samples = self._samples(nominal)
        width_g = max(3, len(str(len(combos) - 1)))
        width_m = max(3, len(str(len(samples) - 1)))
        points: list[Point] = []
        for g, combo in enumerate(combos):
            labels = {a.name: a.labels[i] for a, i in zip(self.grid, combo, strict=True) if a.named}
            grid_values: dict[str, Scalar] = {}
            for a, i in zip(self.grid, combo, strict=True):
                grid_values.update(a.settings[i])
            for s, drawn in enumerate(samples):
                parts = ([f"g{g:0{width_g}d}"] if self.grid else []) + ([f"m{s:0{width_m}d}"] if self.monte_carlo else [])
                points.append(Point("-".join(parts), len(points), labels, {**grid_values, **drawn}))
        return points

    def _samples(self, nominal: Mapping[str, float]) -> list[dict[str, Scalar]]:
        if self.monte_carlo is None:
            return [{}]
        mc = self.monte_carlo
        out = []
        for s in range(mc.samples):
            rng = np.random.default_rng([mc.seed, s])
            out.append({k: d.draw(rng, nominal.get(k)) for k, d in mc.params.items()})
        return out

    def fingerprint(self, points: Sequence[Point], engine: str) -> str:
        """What a results table must have been made by for ``--resume`` to continue it."""
        text = json.dumps(
            {"base": self.base, "duration_s": self.duration_s, "set": dict(self.fixed), "engine": engine,
             "points": [[p.id, {k: format_value(v) for k, v in p.values.items()}] for p in points]},
            sort_keys=True,
        )
        return hashlib.sha256(text.encode()).hexdigest()


def _claims(source: str, spec: Any, grid: Sequence[Axis]) -> tuple[Claim, ...]:
    if not isinstance(spec, list):
        raise StudyError(f"{source}: report: give a list of {{section, claim, metric, where, printed}} entries")
    claims = []
    for n, entry in enumerate(spec, 1):
        where = f"report entry {n}"
        if not isinstance(entry, Mapping):
            raise StudyError(f"{source}: {where}: give section, claim and metric, got {entry!r}")
        unknown = sorted(set(map(str, entry)) - set(CLAIM_KEYS))
        if unknown:
            raise StudyError(f"{source}: {where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(CLAIM_KEYS)}")
        for key in ("section", "claim", "metric"):
            if not isinstance(entry.get(key), str) or not entry[key].strip():
                raise StudyError(f"{source}: {where}: {key} must be a text")
        printed = entry.get("printed")
        if printed is not None and not _is_number(printed):
            raise StudyError(f"{source}: {where}: printed must be a number, got {printed!r}")
        selection = entry.get("where", {}) or {}
        if not isinstance(selection, Mapping):
            raise StudyError(f"{source}: {where}: where maps grid axes to values, got {selection!r}")
        axes = {a.name: a for a in grid}
        for axis_name, value in selection.items():
            if axis_name not in axes:
                raise StudyError(f"{source}: {where}: where names {axis_name!r}, not a grid axis "
                                 f"({', '.join(axes) or 'the study has no grid'})")
            if axes[axis_name].label_of(value) is None:
                raise StudyError(f"{source}: {where}: where {axis_name}: {value!r} is not one of the axis' values "
                                 f"({', '.join(axes[axis_name].labels)})")
        claims.append(Claim(entry["section"], entry["claim"], entry["metric"], dict(selection),
                            None if printed is None else float(printed)))
    return tuple(claims)


def parse_study(data: Any, source: str, name: str) -> Study:
    """A :class:`Study` from the parsed YAML ``data`` (``source`` names the file in messages)."""
    if not isinstance(data, Mapping):
        raise StudyError(f"{source}: a study file is a mapping with base, grid and/or monte_carlo")
    unknown = sorted(set(map(str, data)) - set(TOP_LEVEL_KEYS))
    if unknown:
        raise StudyError(f"{source}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(TOP_LEVEL_KEYS)}")
    base = data.get("base")
    if not isinstance(base, str) or not base:
        raise StudyError(f"{source}: base must name a scenario ('./scanner sim --list' lists them), got {base!r}")
    duration = data.get("duration_s")
    if duration is not None and not (_is_number(duration) and duration > 0):
        raise StudyError(f"{source}: duration_s must be a number > 0 s, got {duration!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise StudyError(f"{source}: description must be a text")
    fixed_spec = data.get("set", {}) or {}
    if not isinstance(fixed_spec, Mapping):
        raise StudyError(f"{source}: set: give node.param: value entries, got {fixed_spec!r}")
    fixed = {_check_name(source, "set", k): _check_scalar(source, f"set.{k}", v) for k, v in fixed_spec.items()}
    grid_spec = data.get("grid")
    if grid_spec is not None and (not isinstance(grid_spec, Mapping) or not grid_spec):
        raise StudyError(f"{source}: grid: give node.param: [values] entries or named axes, got {grid_spec!r}")
    grid = tuple(_axis(source, k, v) for k, v in (grid_spec or {}).items())
    mc = _monte_carlo(source, data["monte_carlo"]) if data.get("monte_carlo") is not None else None
    if not grid and mc is None:
        raise StudyError(f"{source}: the study has no points: give grid, monte_carlo or both")
    seen: dict[str, str] = {k: "set" for k in fixed}
    for owner, names in [(f"grid.{a.name}", a.parameters) for a in grid] + [("monte_carlo", tuple(mc.params) if mc else ())]:
        for p in names:
            if p in seen:
                raise StudyError(f"{source}: {p} is set twice (in {seen[p]} and in {owner})")
            seen[p] = owner
    metrics_spec = data.get("metrics", []) or []
    if not isinstance(metrics_spec, list) or not all(isinstance(m, str) and m for m in metrics_spec):
        raise StudyError(f"{source}: metrics: give a list of metric columns, e.g. [scan.steady.rms_m]")
    claims = _claims(source, data["report"], grid) if data.get("report") is not None else ()
    threshold = _threshold(source, data["threshold"], grid) if data.get("threshold") is not None else None
    return Study(name, source, description.strip(), base, None if duration is None else float(duration), fixed, grid, mc,
                 tuple(metrics_spec), claims, threshold)


def shipped_dir() -> Path:
    """The folder of the shipped studies: ``share/scan_nodes/studies`` of the installed package."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory("scan_nodes")) / "studies"
    except (PackageNotFoundError, OSError, ValueError) as exc:
        raise StudyError(f"the shipped studies are not found (is scan_nodes built and AMENT_PREFIX_PATH set?): {exc}") from None


def shipped_studies() -> dict[str, Path]:
    """Name -> file of every shipped study."""
    folder = shipped_dir()
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))} if folder.is_dir() else {}


def load_study(ref: str) -> Study:
    """The study in file ``ref``, or the shipped study named ``ref``."""
    import yaml

    path = Path(ref)
    if not path.is_file():
        if path.suffix in (".yaml", ".yml") or "/" in ref:
            raise StudyError(f"study file {ref} does not exist")
        shipped = shipped_studies()
        if ref not in shipped:
            names = ", ".join(shipped) or "none found"
            raise StudyError(f"unknown study {ref!r}: not a file, and not a shipped study ({names}; --list lists them)")
        path = shipped[ref]
    source = path.name
    from scan_nodes.sim.paramfile import RclTypedLoader

    try:
        # Values typed as rcl types them, as in parameter files and -p (1e1 is 10.0).
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=RclTypedLoader)
    except UnicodeDecodeError as exc:
        raise StudyError(f"study file {ref} is not UTF-8 text (byte {exc.start}); study files are UTF-8 YAML") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise StudyError(f"{source}: not valid YAML{at}: {getattr(exc, 'problem', None) or exc}") from None
    except OSError as exc:
        raise StudyError(f"study file {ref}: {exc.strerror or exc}") from None
    return parse_study(data, source, path.stem)


def describe(study: Study) -> Iterable[str]:
    """Lines that say what the study runs (for the CLI and the summary)."""
    yield f"base {study.base}, {study.duration_s if study.duration_s is not None else 'the base duration'} s a point"
    for k, v in study.fixed.items():
        yield f"set {k} = {format_value(v)}"
    for a in study.grid:
        if a.named:
            yield f"grid {a.name}: " + "; ".join(
                f"{label} ({', '.join(f'{k}={format_value(v)}' for k, v in s.items())})" for label, s in zip(a.labels, a.settings, strict=True))
        else:
            yield f"grid {a.name}: {', '.join(a.labels)}"
    if study.monte_carlo:
        mc = study.monte_carlo
        yield f"monte carlo: {mc.samples} samples, seed {mc.seed}" + (" (for every grid point)" if study.grid else "")
        for k, d in mc.params.items():
            yield f"  {k}: {d.describe()}"
