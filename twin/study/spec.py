"""Study specifications: what to vary, how, and how often, read from TOML.

A spec is a TOML file::

    [study]
    name = "backlash"            # used in titles
    seconds = 5.0                # simulated time per run [s]
    roll0_deg = -5.0             # initial roll [deg]
    pitch0_deg = 5.0             # initial pitch [deg]
    controller = "lqr"           # lqr | pid | survey-lqr (twin.controllers)
    sensors = "gy86"             # gy86 (MPU-6050 and encoder models) | ideal | truth
    seeds = 4                    # runs per point: seeds 0..3 (or an explicit list)
    seed = 1                     # spec seed: random draws (and nothing else)
    samples = 20                 # joint draws of the random parameters (if any)
    params = "base.toml"         # optional parameter file, relative to the spec
    plot_metrics = ["rms_roll_deg", "energy_j"]   # panels of the default plots

    [base]                       # fixed overrides by dotted name
    "motor_rw.lpf_cutoff" = 30.0

    [[vary]]                     # a list of values
    name = "robot.rim_radius"
    values = [0.005, 0.01]

    [[vary]]                     # an evenly spaced grid (log = true: geometric)
    name = "lqr.max_angle_deg"
    grid = { start = 5.0, stop = 20.0, num = 4 }

    [[vary]]                     # a random range, one draw per sample
    name = "motor_rw.supply_voltage"
    random = { low = 10.0, high = 12.6 }      # dist = "uniform" | "loguniform"

    [[case]]                     # explicit points (one-at-a-time sweeps), with labels
    label = "Kp x10"
    "pid.roll_kp" = 1200.0

Every ``[[vary]]`` with values or a grid is one axis; all random ranges together form one
axis of ``samples`` joint draws; the ``[[case]]`` list is one axis. The points are the
Cartesian product of the axes, in spec order (the first axis varies slowest). A name may
be a parameter's dotted name, a run setting (``seconds``, ``roll0_deg``,
``pitch0_deg``, ``controller``, ``sensors``) or a controller gain
(:mod:`twin.study.gains`, e.g. ``pid.roll_kp``, ``survey_lqr.q1``). ``[study] scenario``
names a scenario file (:mod:`twin.scenario`) whose initial state and impulses replace
``roll0_deg`` and ``pitch0_deg``.

Random draws come from ``numpy.random.default_rng(seed)``, in spec order, so the same spec
gives the same points. Each point runs with the same run seeds (common random numbers:
differences between points are not masked by different noise draws).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.limits import MAX_SECONDS, MAX_SEED
from twin.params import ParameterError, load_params
from twin.study.gains import GAINS, check_gain
from twin.study.runmetrics import METRICS
from twin.tomlfile import read_toml

RUN_SETTINGS: dict[str, type | tuple[type, ...]] = {
    "seconds": (int, float),
    "roll0_deg": (int, float),
    "pitch0_deg": (int, float),
    "controller": str,
    "sensors": str,
}
"""Run-level settings a spec may set in ``[study]`` or vary like a parameter."""

SENSORS = ("gy86", "ideal", "truth")
"""The sensor modes of :func:`twin.loop.simulate` (``twin.loop.SENSOR_MODES``)."""
_STUDY_KEYS = {"name", "description", "seeds", "seed", "samples", "params", "plot_metrics",
               "scenario", *RUN_SETTINGS}
_DEFAULTS: dict[str, Any] = {"seconds": 5.0, "roll0_deg": -5.0, "pitch0_deg": 5.0,
                             "controller": "lqr", "sensors": "gy86"}


def is_setting(name: str) -> bool:
    """Whether ``name`` is a run setting or a controller gain, not a Params field."""
    return name in RUN_SETTINGS or name in GAINS
MAX_RUNS = 1_000_000


class SpecError(ValueError):
    """A study spec is wrong; the message is one line naming the file and the field."""


@dataclass(frozen=True)
class Axis:
    """One axis of the design: a list of partial assignments ``{name: value}``.

    ``names`` are the parameters it sets; ``labels`` name each entry (case labels, or the
    value itself for a single-parameter axis).
    """

    names: tuple[str, ...]
    entries: tuple[dict[str, Any], ...]
    labels: tuple[str, ...]
    kind: str  # "values" | "grid" | "random" | "case"


@dataclass(frozen=True)
class Point:
    """One design point: the settings and overrides every run of the point shares."""

    point_id: int
    label: str
    values: dict[str, Any]
    """The varied names and their values at this point (run settings included)."""
    overrides: dict[str, Any]
    """Every parameter override (base and varied), by dotted name."""
    settings: dict[str, Any]
    """Run settings: seconds, roll0_deg, pitch0_deg, controller."""


@dataclass(frozen=True)
class RunSpec:
    """One run: a point with one seed. Everything in it is plain data (picklable)."""

    run_id: int
    point_id: int
    seed_index: int
    seed: int
    label: str
    values: dict[str, Any]
    overrides: dict[str, Any]
    settings: dict[str, Any]
    params_file: str | None = None

    @property
    def key(self) -> str:
        """A digest of everything that determines the run's result (for ``--resume``)."""
        blob = json.dumps([self.run_id, self.seed, self.overrides, self.settings,
                           self.params_file], sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Spec:
    """A parsed, validated study spec."""

    name: str
    description: str
    settings: dict[str, Any]
    seeds: tuple[int, ...]
    seed: int
    samples: int
    base: dict[str, Any]
    axes: tuple[Axis, ...]
    params_file: str | None = None
    source: str = "<spec>"
    plot_metrics: tuple[str, ...] = ()
    points: tuple[Point, ...] = field(default=(), repr=False)

    @property
    def varied(self) -> tuple[str, ...]:
        """Every varied name, in axis order."""
        return tuple(n for a in self.axes for n in a.names)

    def runs(self) -> list[RunSpec]:
        """Every run, ordered by run id (point-major, then seed)."""
        out = []
        for p in self.points:
            for j, s in enumerate(self.seeds):
                out.append(RunSpec(
                    run_id=p.point_id * len(self.seeds) + j, point_id=p.point_id,
                    seed_index=j, seed=s, label=p.label, values=p.values,
                    overrides=p.overrides, settings=p.settings,
                    params_file=self.params_file,
                ))
        return out

    @property
    def digest(self) -> str:
        """A digest of the runs this spec defines (a resumed study must match it)."""
        blob = json.dumps([r.key for r in self.runs()])
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def load_spec(path: str | Path) -> Spec:
    """Read and validate a spec file.

    Raises
    ------
    SpecError
        The file is missing, not TOML, or a field is wrong (one line, naming the field).
    """
    path = Path(path)
    data = read_toml(path, "spec", SpecError)
    return parse_spec(data, source=str(path), root=path.parent)


def parse_spec(data: Mapping[str, Any], *, source: str = "<spec>",
               root: Path | None = None) -> Spec:
    """Validate a spec given as a mapping (the parsed TOML) and expand its points.

    Every point's parameters are built with :meth:`Params.replace`, so an unknown or out
    of range parameter fails here, before any run starts.
    """
    try:
        return _parse(data, source, root or Path.cwd())
    except SpecError as exc:
        raise SpecError(f"{source}: {exc}") from None


def _parse(data: Mapping[str, Any], source: str, root: Path) -> Spec:
    unknown = set(data) - {"study", "base", "vary", "case"}
    if unknown:
        raise SpecError(f"unknown table(s) {', '.join(sorted(unknown))} "
                        "(expected study, base, vary, case)")
    study = _table(data.get("study", {}), "study")
    bad = set(study) - _STUDY_KEYS
    if bad:
        raise SpecError(f"study.{sorted(bad)[0]}: unknown key "
                        f"(known: {', '.join(sorted(_STUDY_KEYS))})")
    settings = dict(_DEFAULTS)
    for key in RUN_SETTINGS:
        if key in study:
            settings[key] = _setting(key, study[key], f"study.{key}")
    seeds = _seeds(study.get("seeds", 1))
    seed = study.get("seed", 0)
    if not _is_int(seed) or seed < 0:
        raise SpecError(f"study.seed: expected a non-negative integer, got {seed!r}")
    samples = study.get("samples", 0)
    if not _is_int(samples) or samples < 0:
        raise SpecError(f"study.samples: expected a non-negative integer, got {samples!r}")
    if samples * len(seeds) > MAX_RUNS:  # refused before a single draw is made
        raise SpecError(f"study.samples: {samples} samples x {len(seeds)} seeds is more "
                        f"than {MAX_RUNS} runs")
    settings["scenario"] = ""
    if "scenario" in study:
        if not isinstance(study["scenario"], str):
            raise SpecError("study.scenario: expected a scenario file name")
        settings["scenario"] = str((root / study["scenario"]).resolve())
        from twin.scenario import load_scenario

        try:
            load_scenario(settings["scenario"])
        except ParameterError as exc:
            raise SpecError(f"study.scenario: {exc}") from None
    params_file = None
    if "params" in study:
        if not isinstance(study["params"], str):
            raise SpecError("study.params: expected a file name")
        params_file = str((root / study["params"]).resolve())
    try:
        base_params = load_params(params_file)
    except ParameterError as exc:
        raise SpecError(f"study.params: {exc}") from None
    plot_metrics = study.get("plot_metrics", [])
    if not isinstance(plot_metrics, list) or any(m not in METRICS for m in plot_metrics):
        raise SpecError(f"study.plot_metrics: expected a list of {', '.join(METRICS)}")
    base = _flatten(_table(data.get("base", {}), "base"), "")
    for name in list(base):
        if name in RUN_SETTINGS:
            raise SpecError(f"base.{name}: run settings go in [study]")
        if name in GAINS:
            settings[name] = _coerce(name, base.pop(name), GAINS[name], f"base.{name}")
    defaults = base_params.flat()
    rng = np.random.default_rng(seed)
    axes = _axes(data, defaults, rng, samples)
    names = [n for a in axes for n in a.names]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SpecError(f"{sorted(dup)[0]}: varied on more than one axis")
    n_points = math.prod(len(a.entries) for a in axes)
    if n_points * len(seeds) > MAX_RUNS:
        raise SpecError(f"{n_points * len(seeds)} runs: more than {MAX_RUNS}")
    points = []
    for i, combo in enumerate(itertools.product(*(range(len(a.entries)) for a in axes))):
        values: dict[str, Any] = {}
        labels = []
        for a, k in zip(axes, combo, strict=True):
            values.update(a.entries[k])
            labels.append(a.labels[k])
        overrides = {**base, **{k: v for k, v in values.items() if not is_setting(k)}}
        point_settings = {**settings, **{k: v for k, v in values.items() if is_setting(k)}}
        for n in names:  # a case that leaves a varied name alone has it at its base value
            if n not in values:
                values[n] = (point_settings.get(n, GAINS.get(n)) if is_setting(n)
                             else base.get(n, defaults[n]))
        try:
            base_params.replace(overrides)
        except ParameterError as exc:
            where = f"point {i} ({', '.join(labels)})" if labels else "base"
            raise SpecError(f"{where}: {exc}") from None
        from twin.study.execute import check_controller

        try:
            check_controller(point_settings["controller"])
        except ValueError as exc:
            raise SpecError(f"controller: {exc}") from None
        points.append(Point(i, ", ".join(labels) or "base", values, overrides,
                            point_settings))
    return Spec(
        name=str(study.get("name", Path(source).stem)),
        description=str(study.get("description", "")),
        settings=settings, seeds=seeds, seed=seed, samples=samples, base=base,
        axes=tuple(axes), params_file=params_file, source=source,
        plot_metrics=tuple(plot_metrics), points=tuple(points),
    )


def _axes(data: Mapping[str, Any], defaults: Mapping[str, Any],
          rng: np.random.Generator, samples: int) -> list[Axis]:
    vary = data.get("vary", [])
    if not isinstance(vary, list):
        raise SpecError("vary: expected [[vary]] tables")
    axes: list[Axis] = []
    random_names: list[str] = []
    random_draws: list[list[Any]] = []
    random_at: int | None = None
    for i, entry in enumerate(vary):
        entry = _table(entry, f"vary[{i}]")
        name = entry.get("name")
        if not isinstance(name, str):
            raise SpecError(f"vary[{i}].name: expected a parameter's dotted name")
        where = f"vary[{i}] ({name})"
        default = _default_of(name, defaults, where)
        modes = [k for k in ("values", "grid", "random") if k in entry]
        extra = set(entry) - {"name", "values", "grid", "random"}
        if extra:
            raise SpecError(f"{where}: unknown key {sorted(extra)[0]!r}")
        if len(modes) != 1:
            raise SpecError(f"{where}: give exactly one of values, grid, random")
        mode = modes[0]
        if mode == "values":
            vals = entry["values"]
            if not isinstance(vals, list) or not vals:
                raise SpecError(f"{where}.values: expected a non-empty list")
            vals = [_coerce(name, v, default, f"{where}.values") for v in vals]
        elif mode == "grid":
            vals = [_coerce(name, v, default, f"{where}.grid")
                    for v in _grid(_table(entry["grid"], f"{where}.grid"), f"{where}.grid")]
        else:
            if samples <= 0:
                raise SpecError(f"{where}: a random range needs study.samples > 0")
            draws = draw_random(_table(entry["random"], f"{where}.random"), rng, samples,
                            f"{where}.random")
            random_names.append(name)
            random_draws.append([_coerce(name, v, default, f"{where}.random")
                                 for v in draws])
            if random_at is None:
                random_at = len(axes)
            continue
        axes.append(Axis((name,), tuple({name: v} for v in vals),
                         tuple(_label(v) for v in vals), mode))
    if random_names:
        entries = tuple({n: d[k] for n, d in zip(random_names, random_draws, strict=True)}
                        for k in range(samples))
        assert random_at is not None
        axes.insert(random_at, Axis(tuple(random_names), entries,
                                    tuple(f"sample {k}" for k in range(samples)), "random"))
    cases = data.get("case", [])
    if cases:
        if not isinstance(cases, list):
            raise SpecError("case: expected [[case]] tables")
        entries_c: list[dict[str, Any]] = []
        labels: list[str] = []
        case_names: list[str] = []
        for i, case in enumerate(cases):
            case = dict(_table(case, f"case[{i}]"))
            label = case.pop("label", f"case {i}")
            flat = _flatten(case, "")
            for n in flat:
                flat[n] = _coerce(n, flat[n], _default_of(n, defaults, f"case[{i}]"),
                                  f"case[{i}].{n}")
                if n not in case_names:
                    case_names.append(n)
            entries_c.append(flat)
            labels.append(str(label))
        if len(set(labels)) != len(labels):
            raise SpecError("case: labels must be unique")
        axes.append(Axis(tuple(case_names), tuple(entries_c), tuple(labels), "case"))
    return axes


def _default_of(name: str, defaults: Mapping[str, Any], where: str) -> Any:
    if name in RUN_SETTINGS:
        return _DEFAULTS[name]
    if name in GAINS:
        return GAINS[name]
    if name not in defaults:
        section = name.partition(".")[0]
        known = sorted({k.partition(".")[0] for k in defaults})
        hint = (f"unknown section {section!r} (known: {', '.join(known)})"
                if section not in known else "unknown parameter")
        raise SpecError(f"{where}: {name}: {hint}")
    return defaults[name]


def _coerce(name: str, value: Any, default: Any, where: str) -> Any:
    """The value in the parameter's own type: ints stay ints, floats become floats."""
    if name in RUN_SETTINGS:
        return _setting(name, value, where)
    if name in GAINS:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SpecError(f"{where}: {name} expects a number, got {value!r}")
        try:
            check_gain(name, float(value))
        except ValueError as exc:
            raise SpecError(f"{where}: {exc}") from None
        return float(value)
    if isinstance(default, (bool, str)):
        if type(value) is not type(default):
            raise SpecError(f"{where}: {name} expects a {type(default).__name__}, "
                            f"got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise SpecError(f"{where}: {name} expects a number, got {value!r}")
    if isinstance(default, int):
        if float(value) != round(float(value)):
            raise SpecError(f"{where}: {name} expects an integer, got {value!r}")
        return round(float(value))
    return float(value)


def _setting(key: str, value: Any, where: str) -> Any:
    kind = RUN_SETTINGS[key]
    if isinstance(value, bool) or not isinstance(value, kind):
        raise SpecError(f"{where}: expected {'a string' if kind is str else 'a number'}, "
                        f"got {value!r}")
    if key == "seconds" and not (math.isfinite(value) and 0 < value <= MAX_SECONDS):
        raise SpecError(f"{where}: must be > 0 s and at most {MAX_SECONDS:g} s, got {value!r}")
    if key in ("roll0_deg", "pitch0_deg") and not (math.isfinite(value) and abs(value) < 90):
        raise SpecError(f"{where}: must be within (-90, 90) deg (and, when run, inside the "
                        f"fall angle run.fall_angle_deg), got {value!r}")
    if key == "sensors" and value not in SENSORS:
        raise SpecError(f"{where}: expected one of {', '.join(SENSORS)}, got {value!r}")
    return float(value) if kind is not str else value


def _grid(g: Mapping[str, Any], where: str) -> list[float]:
    extra = set(g) - {"start", "stop", "num", "log"}
    if extra:
        raise SpecError(f"{where}: unknown key {sorted(extra)[0]!r}")
    try:
        start, stop, num = float(g["start"]), float(g["stop"]), g["num"]
    except (KeyError, TypeError, ValueError):
        raise SpecError(f"{where}: expected {{ start, stop, num }}") from None
    if not _is_int(num) or num < 1:
        raise SpecError(f"{where}.num: expected a positive integer, got {num!r}")
    if num > MAX_RUNS:  # refused before the grid is built
        raise SpecError(f"{where}.num: {num} points is more than {MAX_RUNS} runs")
    if g.get("log", False):
        if start <= 0 or stop <= 0:
            raise SpecError(f"{where}: a log grid needs start and stop > 0")
        return np.geomspace(start, stop, num).tolist()
    return np.linspace(start, stop, num).tolist()


def draw_random(r: Mapping[str, Any], rng: np.random.Generator, n: int,
                where: str) -> list[float]:
    """``n`` draws from a random range ``{ low, high, dist }`` (``[[vary]] random``).

    ``dist`` is ``"uniform"`` (the default) or ``"loguniform"`` (uniform in log). Also
    the domain randomization of the Gymnasium environment (:mod:`twin.envs`).

    Raises
    ------
    SpecError
        The table is wrong; the message starts with ``where``.
    """
    extra = set(r) - {"low", "high", "dist"}
    if extra:
        raise SpecError(f"{where}: unknown key {sorted(extra)[0]!r}")
    try:
        low, high = float(r["low"]), float(r["high"])
    except (KeyError, TypeError, ValueError):
        raise SpecError(f"{where}: expected {{ low, high }}") from None
    if not low < high:
        raise SpecError(f"{where}: need low < high, got {low} and {high}")
    dist = r.get("dist", "uniform")
    if dist == "uniform":
        return rng.uniform(low, high, n).tolist()
    if dist == "loguniform":
        if low <= 0:
            raise SpecError(f"{where}: loguniform needs low > 0")
        return np.exp(rng.uniform(math.log(low), math.log(high), n)).tolist()
    raise SpecError(f"{where}.dist: expected uniform or loguniform, got {dist!r}")


def _seeds(value: Any) -> tuple[int, ...]:
    if _is_int(value):
        if not 1 <= value <= MAX_RUNS:  # refused before the seeds are listed
            raise SpecError(f"study.seeds: expected a count in [1, {MAX_RUNS}], got {value!r}")
        return tuple(range(value))
    if isinstance(value, list) and len(value) > MAX_RUNS:
        raise SpecError(f"study.seeds: {len(value)} seeds is more than {MAX_RUNS} runs")
    if isinstance(value, list) and value and all(_is_int(v) and 0 <= v <= MAX_SEED
                                                 for v in value):
        if len(set(value)) != len(value):
            raise SpecError("study.seeds: seeds must be distinct")
        return tuple(value)
    raise SpecError(f"study.seeds: expected a count or a list of integers in [0, 2^63 - 1], "
                    f"got {value!r}")


def _table(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise SpecError(f"{where}: expected a table")
    return value


def _flatten(table: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """``{"a": {"b": 1}, "c.d": 2}`` -> ``{"a.b": 1, "c.d": 2}``."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{name}."))
        else:
            out[name] = v
    return out


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _label(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)
