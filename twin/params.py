"""The twin's parameters: one frozen source of truth, in SI units.

Every physical number the URDF, the analytic model, the simulation and the controller
design use comes from here. Defaults are Table I of Neves & Angélico ("A discrete LQR
applied to a self-balancing reaction wheel unicycle: modeling, construction and
control"; facts checked in docs/paper-check.md) unless a
field's ``source`` says otherwise. Derived values are properties, never stored copies.

Parameters are grouped in sections (frozen dataclasses). A TOML file may override any
subset, section by section::

    [robot]
    rim_radius = 0.01

    [motor_rw]
    resistance = 0.7

Overrides are also accepted by dotted name (``"robot.rim_radius"``), which is how
studies vary them. An unknown key, a wrong type or an impossible value raises
:class:`ParameterError`, whose one-line message names the field.

Coupled parameters (:data:`COUPLINGS`): Table I's J_br (body plus reaction wheel about
the pitch axis) contains half the reaction wheel's J_r, and J_bw (body plus travel wheel
about the roll axis) half the travel wheel's J_w. An override of J_r alone moves J_br by
half its change, so the body link's own moment stays fixed (a heavier wheel plate, not
a lighter body); the same for J_w and J_bw. An override that sets J_br (or J_bw) too sets
it independently: the value given is used as it is. Fits, studies and examples all
override through :meth:`Params.replace` or :func:`load_params`, so one changed value
gives them the same consistent robot.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twin.tomlfile import read_toml

if TYPE_CHECKING:
    from twin.sensor_params import Actuation, Encoders, Estimator, Imu


class ParameterError(ValueError):
    """A parameter file or override is wrong; the message names the field."""


def param(
    default: Any,
    unit: str,
    doc: str,
    source: str = "Table I",
    *,
    low: float | None = None,
    low_inclusive: bool = False,
    high: float | None = None,
) -> Any:
    """A dataclass field carrying its unit, meaning, source and allowed range."""
    return field(
        default=default,
        metadata={
            "unit": unit,
            "doc": doc,
            "source": source,
            "low": low,
            "low_inclusive": low_inclusive,
            "high": high,
        },
    )


def positive(default: float, unit: str, doc: str, source: str = "Table I", *,
             low: float | None = None, high: float | None = None) -> Any:
    """A strictly positive parameter; ``low`` (inclusive) and ``high`` narrow it to a
    physically plausible range."""
    if low is None:
        return param(default, unit, doc, source, low=0.0, high=high)
    return param(default, unit, doc, source, low=low, low_inclusive=True, high=high)


def nonnegative(default: float, unit: str, doc: str, source: str = "Table I", *,
                high: float | None = None) -> Any:
    """A parameter that may be zero but not negative (and at most ``high``)."""
    return param(default, unit, doc, source, low=0.0, low_inclusive=True, high=high)


def valid_range(f: dataclasses.Field[Any]) -> str:
    """A field's valid range as text, e.g. ``(0, 100] kg`` or ``>= 0 m``."""
    low, high = f.metadata.get("low"), f.metadata.get("high")
    unit = f.metadata.get("unit", "")
    unit = "" if unit in ("", "-") else f" {unit}"
    if low is None and high is None:
        return "any finite number"
    if high is None:
        return f"{'>=' if f.metadata.get('low_inclusive') else '>'} {low:g}{unit}"
    if low is None:
        return f"<= {high:g}{unit}"
    left = "[" if f.metadata.get("low_inclusive") else "("
    return f"{left}{low:g}, {high:g}]{unit}"


class Section:
    """Mixin for parameter sections: validation on construction."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            _check_field(f, getattr(self, f.name))


def _check_field(f: dataclasses.Field[Any], value: Any) -> None:
    name = f.name
    default = f.default
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f"{name}: expected true or false, got {value!r}")
        return
    if isinstance(default, int | float) and default is not None:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{name}: expected a number, got {value!r}")
        if isinstance(default, int) and not isinstance(default, bool) and not isinstance(
            value, int
        ):
            raise ParameterError(f"{name}: expected an integer, got {value!r}")
        if not math.isfinite(value):
            raise ParameterError(f"{name}: must be finite ({valid_range(f)}), got {value!r}")
        low, high = f.metadata.get("low"), f.metadata.get("high")
        unit = f.metadata.get("unit", "")
        below = low is not None and (value < low if f.metadata.get("low_inclusive")
                                     else value <= low)
        if below:
            op = ">=" if f.metadata.get("low_inclusive") else ">"
            raise ParameterError(f"{name}: must be {op} {low:g} {unit} (valid range "
                                 f"{valid_range(f)}), got {value!r}")
        if high is not None and value > high:
            raise ParameterError(f"{name}: must be <= {high:g} {unit} (valid range "
                                 f"{valid_range(f)}), got {value!r}")
        return
    if isinstance(default, str) and not isinstance(value, str):
        raise ParameterError(f"{name}: expected a string, got {value!r}")


@dataclass(frozen=True)
class Robot(Section):
    """Geometry and mass properties of the three bodies (Table I and assumptions).

    Symbols follow the paper: the travel wheel (w), the body (b) and the reaction
    wheel (r). Moments of inertia are about each part's own centre of mass, the way
    the Lagrangian (eq. 10) adds them to the point-mass translational energy (eq. 6).
    """

    reaction_wheel_radius: float = positive(0.2, "m", "R_r, reaction wheel radius",
                                            low=0.01, high=2.0)
    wheel_radius: float = positive(0.071, "m", "R_w, travel wheel radius (to the contact)",
                                   low=0.005, high=1.0)
    body_com_height: float = positive(
        0.18632, "m", "L, travel-wheel axle to body centre of mass",
        low=0.01, high=2.0,
    )
    rw_offset: float = positive(
        0.1503, "m", "d, body centre of mass to reaction wheel centre",
        low=0.01, high=2.0,
    )
    rw_mass: float = positive(0.47568, "kg", "M_r, reaction wheel mass",
                              low=1e-3, high=100.0)
    body_mass: float = positive(1.23913, "kg", "M_b, body mass",
                                low=1e-3, high=100.0)
    wheel_mass: float = positive(0.30220, "kg", "M_w, travel wheel mass",
                                 low=1e-3, high=100.0)
    gravity: float = positive(9.8, "m/s^2", "g, acceleration of gravity",
                              low=0.1, high=100.0)
    rw_inertia: float = positive(
        0.013472, "kg m^2", "J_r, reaction wheel moment about its spin (roll) axis",
        low=1e-6, high=10.0,
    )
    wheel_inertia: float = positive(
        0.00077, "kg m^2", "J_w, travel wheel moment about its spin (pitch) axis",
        low=1e-7, high=10.0,
    )
    body_rw_pitch_inertia: float = positive(
        0.03937, "kg m^2", "J_br, body plus reaction wheel about the pitch axis",
        low=1e-6, high=10.0,
    )
    body_wheel_roll_inertia: float = positive(
        0.03458, "kg m^2", "J_bw, body plus travel wheel about the roll axis",
        low=1e-6, high=10.0,
    )
    rim_radius: float = positive(
        0.005,
        "m",
        "r, radius of curvature of the convex rim in the roll plane",
        "assumption: the paper says 'convex wheel' (point contact) without a radius; "
        "down to 1e-12 m, the knife edge the analytic model is compared at",
        low=1e-12, high=1.0,
    )
    body_yaw_inertia: float = positive(
        0.00207,
        "kg m^2",
        "body moment about its vertical axis (not in the paper's planar model)",
        "assumption: a 1.24 kg box with a 10 cm x 10 cm footprint, m(a^2+b^2)/12",
        low=1e-6, high=10.0,
    )
    rw_thickness: float = positive(
        0.005, "m", "reaction wheel plate thickness (visual only)", "paper, Sec. II: 5 mm plate",
        low=1e-4, high=0.5,
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.rim_radius >= self.wheel_radius:
            raise ParameterError(
                f"rim_radius: must be smaller than wheel_radius "
                f"({self.wheel_radius} m), got {self.rim_radius!r}"
            )
        for name in ("body_roll_inertia", "body_pitch_inertia"):
            if getattr(self, name) <= 0:
                raise ParameterError(
                    f"{name}: derived per-link inertia is not positive; "
                    "J_bw must exceed J_w/2 and J_br must exceed J_r/2"
                )
        # A rigid body's principal moments obey the triangle inequality; PyBullet
        # silently zeroes an inertia that does not, which would change the physics.
        moments = {"body roll (J_bw - J_w/2)": self.body_roll_inertia,
                   "body pitch (J_br - J_r/2)": self.body_pitch_inertia,
                   "body_yaw_inertia": self.body_yaw_inertia}
        for name, value in moments.items():
            others = sum(v for n, v in moments.items() if n != name)
            if value > others:
                listed = ", ".join(f"{v:.5g}" for v in moments.values())
                raise ParameterError(
                    f"body_yaw_inertia: the body's moments {listed} kg m^2 violate the "
                    f"triangle inequality ({name} exceeds the sum of the others); change "
                    "J_bw, J_br, J_r, J_w or body_yaw_inertia together"
                )

    # --- derived per-link tensors (docs/model.md, "Per-link inertia tensors") -------
    @property
    def total_mass(self) -> float:
        """M_w + M_b + M_r [kg]."""
        return self.wheel_mass + self.body_mass + self.rw_mass

    @property
    def wheel_diametral_inertia(self) -> float:
        """Travel wheel moment about a diameter [kg m^2]: J_w/2 (thin disk, perpendicular axes)."""
        return self.wheel_inertia / 2.0

    @property
    def rw_diametral_inertia(self) -> float:
        """Reaction wheel moment about a diameter [kg m^2]: J_r/2 (thin plate)."""
        return self.rw_inertia / 2.0

    @property
    def body_roll_inertia(self) -> float:
        """Body's own roll moment about its CM [kg m^2]: J_bw - J_w/2."""
        return self.body_wheel_roll_inertia - self.wheel_diametral_inertia

    @property
    def body_pitch_inertia(self) -> float:
        """Body's own pitch moment about its CM [kg m^2]: J_br - J_r/2."""
        return self.body_rw_pitch_inertia - self.rw_diametral_inertia

    @property
    def rw_height(self) -> float:
        """Reaction wheel centre above the axle, L + d [m]."""
        return self.body_com_height + self.rw_offset

    @property
    def wheel_width(self) -> float:
        """Collision width of the travel wheel, 2 r [m]: a disk swept by the rim radius."""
        return 2.0 * self.rim_radius


@dataclass(frozen=True)
class Motor(Section):
    """A geared DC motor driven by an H-bridge PWM (eqs. 15–16), at the gearbox shaft.

    Torque ``tau = Kt/R (V duty - Ke omega) - Bv omega``, clipped to ``max_torque``,
    where omega is the joint (gearbox output) speed relative to the body.
    """

    torque_constant: float = positive(0.3383, "N m/A", "K_t at the gearbox shaft",
                                      low=1e-3, high=100.0)
    emf_constant: float = positive(0.9454, "V s/rad", "K_e at the gearbox shaft",
                                   low=1e-3, high=100.0)
    resistance: float = positive(0.6, "ohm", "armature resistance",
                                 low=1e-3, high=1000.0)
    viscous_friction: float = nonnegative(0.1, "N m s/rad", "B_v, joint viscous friction",
                                          high=100.0)
    supply_voltage: float = positive(12.0, "V", "H-bridge supply", "eqs. 15-16: 12 PWM",
                                     low=0.1, high=100.0)
    max_torque: float = positive(
        6.0, "N m", "gearbox torque limit", "Sec. II-A: stall torque 6 N m",
        low=1e-3, high=1000.0,
    )
    lpf_cutoff: float = nonnegative(
        30.0,
        "rad/s",
        "first-order low-pass on the duty command, 0 disables it",
        "eq. 1: G_lpf = 30/(s+30), reaction wheel only",
        high=1e4,
    )

    @property
    def stall_torque(self) -> float:
        """Kt V / R [N m]: the electrical stall torque at full duty."""
        return self.torque_constant * self.supply_voltage / self.resistance

    @property
    def duty_gain(self) -> float:
        """d tau / d duty = Kt V / R [N m]."""
        return self.stall_torque

    @property
    def damping(self) -> float:
        """d tau / d omega = -(Kt Ke / R + Bv) [N m s/rad], back-EMF plus friction."""
        return self.torque_constant * self.emf_constant / self.resistance + self.viscous_friction


def _wheel_motor() -> Motor:
    # Table I's wheel motor; eq. 16 prints K_er where K_tw belongs (docs/paper-check.md).
    return Motor(
        torque_constant=0.3531,
        emf_constant=1.3465,
        resistance=2.4,
        viscous_friction=0.1,
        lpf_cutoff=0.0,
    )


@dataclass(frozen=True)
class Contact(Section):
    """Ground contact between the convex rim and the floor (PyBullet dynamics)."""

    lateral_friction: float = nonnegative(
        1.0, "-", "Coulomb friction coefficient", "assumption: rubber on a hard floor",
        high=10.0,
    )
    rolling_friction: float = nonnegative(
        0.0, "m", "rolling resistance", "assumption: the paper models none",
        high=1.0,
    )
    spinning_friction: float = nonnegative(
        0.001, "m", "torsional friction about the contact normal", "assumption: small",
        high=1.0,
    )
    restitution: float = param(0.0, "-", "coefficient of restitution", "assumption",
                               low=0.0, low_inclusive=True, high=1.0)


@dataclass(frozen=True)
class Timing(Section):
    """Physics and control rates. Times are integers in microseconds."""

    physics_dt_us: int = param(1000, "us", "physics step (1 kHz)", "design: 1 kHz physics",
                               low=50, low_inclusive=True, high=10_000)
    control_dt_us: int = param(10000, "us", "control period (100 Hz)", "Sec. III: Ts = 0.01 s",
                               low=100, low_inclusive=True, high=1_000_000)
    solver_iterations: int = param(50, "-", "PyBullet constraint solver iterations",
                                   "PyBullet default",
                                   low=1, low_inclusive=True, high=10_000)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.control_dt_us % self.physics_dt_us:
            raise ParameterError(
                f"control_dt_us: {self.control_dt_us} us is not a whole multiple of "
                f"physics_dt_us = {self.physics_dt_us} us"
            )

    @property
    def physics_dt(self) -> float:
        """Physics step [s]."""
        return self.physics_dt_us * 1e-6

    @property
    def control_dt(self) -> float:
        """Control period Ts [s]."""
        return self.control_dt_us * 1e-6

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return self.control_dt_us // self.physics_dt_us


GAIN_SOURCES = ("printed", "paper-model", "derived")


@dataclass(frozen=True)
class Lqr(Section):
    """Bryson's rule for the paper's DLQR (eqs. 34–37): maximum accepted variations."""

    max_angle_deg: float = positive(15.0, "deg", "roll and pitch", "Sec. IV",
                                    high=90.0)
    max_rate: float = positive(10.0, "rad/s", "roll and pitch rates", "Sec. IV",
                               high=1000.0)
    max_motor_speed_rpm: float = positive(118.0, "rpm", "both wheels' speeds", "Sec. IV",
                                          high=1e5)
    max_duty: float = positive(1.0, "-", "both PWM duties (100 %)", "Sec. IV",
                               high=1.0)
    gain_source: str = param(
        "derived",
        "-",
        "K of the 'lqr' controller: 'printed' (eq. 38 as published, what the robot ran), "
        "'paper-model' (DLQR on eqs. 20-22) or 'derived' (DLQR on the derived model)",
        "Sec. IV's chain (Bryson, ZOH, DLQR) on the twin's own model by default: the printed "
        "roll gains do not stabilize the consistent roll dynamics at 100 Hz, and the gains "
        "designed on eqs. 20-22 leave so little margin that sensor lag turns roll into a "
        "limit cycle (docs/model.md, docs/sensors-and-control.md)",
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.gain_source not in GAIN_SOURCES:
            raise ParameterError(
                f"gain_source: expected one of {', '.join(GAIN_SOURCES)}, got {self.gain_source!r}"
            )


@dataclass(frozen=True)
class Run(Section):
    """What counts as a fall, and where the twin's runs start."""

    fall_angle_deg: float = positive(
        30.0, "deg", "|roll| or |pitch| beyond this ends a run as fallen",
        "assumption: the body box touches the floor near 40 deg",
        high=85.0,
    )


COUPLINGS: dict[str, tuple[str, float]] = {
    "robot.rw_inertia": ("robot.body_rw_pitch_inertia", 0.5),
    "robot.wheel_inertia": ("robot.body_wheel_roll_inertia", 0.5),
}
"""Source parameter -> (composite parameter, share): the composite holds ``share`` times
the source (Table I's J_br = body + J_r/2, J_bw = body + J_w/2; thin disks, the
perpendicular-axes theorem). Overriding the source alone moves the composite by ``share``
times its change (module docstring)."""


def _coupled(current: Params, nested: Mapping[str, Any]) -> Mapping[str, Any]:
    """``nested`` (section -> {name: value}) with :data:`COUPLINGS` applied: a composite
    not set by the override follows its source's change. Non-numeric values are left for
    validation to reject."""
    out = {sec: dict(v) if isinstance(v, Mapping) else v for sec, v in nested.items()}
    for source, (composite, share) in COUPLINGS.items():
        s_sec, _, s_name = source.partition(".")
        c_sec, _, c_name = composite.partition(".")
        given = out.get(s_sec)
        if not isinstance(given, Mapping) or s_name not in given:
            continue
        target = out.setdefault(c_sec, {})
        if not isinstance(target, Mapping) or c_name in target:
            continue  # set independently (or a malformed table, which validation names)
        new = given[s_name]
        if isinstance(new, bool) or not isinstance(new, int | float):
            continue
        old = getattr(getattr(current, s_sec), s_name)
        target[c_name] = getattr(getattr(current, c_sec), c_name) + share * (new - old)
    return out


def _sensor_section(name: str) -> Any:
    # twin.sensor_params imports this module's helpers, so its sections load lazily.
    from twin import sensor_params

    return getattr(sensor_params, name)()


@dataclass(frozen=True)
class ParameterInfo:
    """One parameter as :meth:`Params.describe` lists it."""

    name: str
    """Dotted name, e.g. ``robot.rw_inertia``."""
    value: Any
    unit: str
    doc: str
    source: str


@dataclass(frozen=True)
class Params:
    """All parameter sections of the twin."""

    robot: Robot = field(default_factory=Robot)
    motor_rw: Motor = field(default_factory=Motor)
    motor_wheel: Motor = field(default_factory=_wheel_motor)
    contact: Contact = field(default_factory=Contact)
    timing: Timing = field(default_factory=Timing)
    lqr: Lqr = field(default_factory=Lqr)
    run: Run = field(default_factory=Run)
    imu: Imu = field(default_factory=lambda: _sensor_section("Imu"))
    encoders: Encoders = field(default_factory=lambda: _sensor_section("Encoders"))
    estimator: Estimator = field(default_factory=lambda: _sensor_section("Estimator"))
    actuation: Actuation = field(default_factory=lambda: _sensor_section("Actuation"))

    def replace(self, overrides: Mapping[str, Any]) -> Params:
        """A copy with dotted-name overrides applied, e.g. ``{"robot.rim_radius": 0.01}``
        (coupled parameters follow, :data:`COUPLINGS`)."""
        nested: dict[str, dict[str, Any]] = {}
        for key, value in overrides.items():
            section, _, name = key.partition(".")
            if not name:
                raise ParameterError(f"{key}: expected SECTION.NAME")
            nested.setdefault(section, {})[name] = value
        return self._replace_nested(nested)

    def _replace_nested(self, nested: Mapping[str, Any]) -> Params:
        changes: dict[str, Any] = {}
        sections = {f.name: f for f in dataclasses.fields(self)}
        if all(sec in sections for sec in nested):
            nested = _coupled(self, nested)
        for section, values in nested.items():
            if section not in sections:
                raise ParameterError(
                    f"{section}: unknown parameter section (known: {', '.join(sections)})"
                )
            if not isinstance(values, Mapping):
                raise ParameterError(f"{section}: expected a table of parameters")
            current = getattr(self, section)
            known = {f.name for f in dataclasses.fields(current)}
            for name in values:
                if name not in known:
                    raise ParameterError(f"{section}.{name}: unknown parameter")
            try:
                changes[section] = dataclasses.replace(current, **values)
            except ParameterError as exc:
                raise ParameterError(f"{section}.{exc}") from None
        return dataclasses.replace(self, **changes)

    def flat(self) -> dict[str, Any]:
        """Every parameter by dotted name."""
        out: dict[str, Any] = {}
        for s in dataclasses.fields(self):
            section = getattr(self, s.name)
            for f in dataclasses.fields(section):
                out[f"{s.name}.{f.name}"] = getattr(section, f.name)
        return out

    def describe(self) -> list[ParameterInfo]:
        """Every parameter by dotted name with its value, unit, meaning and source (the
        fields' metadata), in section order."""
        out: list[ParameterInfo] = []
        for s in dataclasses.fields(self):
            section = getattr(self, s.name)
            for f in dataclasses.fields(section):
                out.append(ParameterInfo(f"{s.name}.{f.name}", getattr(section, f.name),
                                         f.metadata.get("unit", ""), f.metadata.get("doc", ""),
                                         f.metadata.get("source", "")))
        return out

    def to_toml(self) -> str:
        """The full parameter set as TOML that :func:`load_params` reads back."""
        lines: list[str] = []
        for s in dataclasses.fields(self):
            section = getattr(self, s.name)
            lines.append(f"[{s.name}]")
            for f in dataclasses.fields(section):
                lines.append(f"{f.name} = {_toml_value(getattr(section, f.name))}")
            lines.append("")
        return "\n".join(lines)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(value)




def load_params(path: str | Path | None = None, base: Params | None = None) -> Params:
    """Parameters from a TOML override file (any subset of sections and keys).

    Raises
    ------
    ParameterError
        The file is missing or not TOML, or a key is unknown, mistyped or out of range.
    """
    params = base if base is not None else Params()
    if path is None:
        return params
    path = Path(path)
    data = read_toml(path, "parameter file", ParameterError)
    try:
        return params._replace_nested(data)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None
