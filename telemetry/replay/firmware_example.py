"""Make firmware-style printf CSV logs: the twin's sensed loop printed as a firmware would.

``python -m telemetry.replay.firmware_example OUT_DIR [--seconds S] [--seed N]`` writes
three synthetic logs (no robot produced them) into ``OUT_DIR``:

* ``nominal.csv``: a robot as built, drawn within :data:`BUILD_SPREAD` around Table I;
* ``changed.csv``: the same kind of robot with a heavier reaction wheel and more wheel
  friction (:data:`CHANGE`), which replay against the nominal twin should flag;
* ``fall.csv``: a robot pushed too hard (:data:`FALL_PUSH_N`), which falls.

Each one runs the twin's sensed closed loop (:class:`twin.loop.ClosedLoop`: GY-86 model
with datasheet noise and a per-run gyro bias, level calibration, Kalman estimator) on the
drawn robot, with the firmware's LQR designed on the nominal parameters (the firmware's
author had only Table I), and a push on the body at about :data:`PUSH_T_S`. What the
firmware prints (:func:`firmware_lines`): a two-line boot banner, a header line, then one
row per control step, in a firmware's mixed units (:data:`HEADER`):

* MCU time in ms from its own crystal (:data:`CLOCK_PPM` fast), a 1 ms late print now and
  then, one 1 ms clock step (an 11 ms interval), a few rows lost (a full UART buffer);
* the onboard roll/pitch estimate in degrees, 3 decimals;
* raw MPU-6050 gyro x, y, z and accelerometer counts, the gyro's y axis printed with the
  opposite sign (the board's convention, not the twin's);
* encoder counts at :data:`ENCODER_CPR` per output revolution (the twin's default is
  different: a column map must say it);
* PWM compare values in −255…255 (the robot's timer is 8-bit per direction:
  ``actuation.pwm_bits = 8``, so the printed value is exactly what the motor got);
* battery in mV (12 V supply, ADC noise of :data:`BATTERY_ADC_NOISE_MV`);
* the last line cut mid-way (the logger stopped). A fall ends with the firmware's marker
  line ``FALL`` after it stops the motors.

The column map that reads them, written from docs/telemetry-format.md, is
``examples/logs/firmware.columns.toml``. Every random choice draws from generators
seeded by ``--seed``; the same seed writes the same bytes.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin import runlog
from twin.params import Params

ENCODER_CPR = 1000
"""The logged robot's encoder counts per gearbox output revolution (both wheels)."""
SENSOR_OVERRIDES: dict[str, object] = {
    "encoders.rw_counts_per_rev": ENCODER_CPR,
    "encoders.wheel_counts_per_rev": ENCODER_CPR,
    "actuation.pwm_bits": 8,
}
"""What the logged robot's electronics differ in from the twin's defaults (its gyro
biases and noise are the twin's GY-86 model's, drawn per run)."""

BUILD_SPREAD: dict[str, float] = {
    "robot.rw_mass": 0.03,
    "robot.body_mass": 0.03,
    "robot.wheel_mass": 0.03,
    "robot.rw_inertia": 0.03,
    "robot.wheel_inertia": 0.03,
    "body_inertia": 0.03,
    "robot.body_com_height": 0.02,
    "motor_rw.viscous_friction": 0.25,
    "motor_wheel.viscous_friction": 0.25,
}
"""Half-width of the uniform relative spread of each parameter of a robot as built:
a few percent on masses, inertias and the centre of mass (parts, glue, cables), tens of
percent on friction (gearboxes differ from one to the next). ``body_inertia`` scales the
body's own three moments together (Table I's J_br and J_bw hold the body plus half the
reaction wheel's and travel wheel's moments, :func:`built_robot`); drawn apart, they
would soon break the triangle inequality of a rigid body, which the body's thin yaw
moment leaves little room for."""

CHANGE: dict[str, tuple[float, float]] = {
    "reaction_wheel": (0.10, 0.20),
    "wheel_friction": (0.30, 0.60),
}
"""A changed robot: its reaction wheel heavier (mass and moment of inertia, relative
range) and its travel-wheel friction higher (relative range), drawn uniform."""

PUSH_T_S = 8.0
"""When the push comes [s since the log's start], give or take :data:`PUSH_JITTER_S`."""
PUSH_JITTER_S = 0.3
PUSH_N = (2.0, 4.0)
"""Push force range [N] for 50 ms at the reaction wheel's height (a hand's nudge)."""
PUSH_DURATION_S = 0.05
FALL_PUSH_N = 30.0
"""A push no controller of this robot recovers from [N, 50 ms]."""
START_TILT_DEG = 2.0
"""Release tilt: roll and pitch drawn uniform in ± this [deg]."""

CLOCK_PPM = 35.0
"""The MCU crystal runs this much fast [ppm]."""
BOOT_MS = 1834
"""MCU time of the first logged row [ms] (boot, sensor start, level calibration)."""
LATE_PRINT_P = 0.02
"""Probability that a row's timestamp is read 1 ms late (an interrupt in between)."""
LOST_ROWS = 4
"""Rows lost to a full UART buffer, at random places."""
BATTERY_ADC_NOISE_MV = 15.0
FALL_MARKER = "FALL"

HEADER = ("ms", "roll_deg", "pitch_deg", "gx", "gy", "gz", "ax", "ay", "az",
          "enc_r", "enc_w", "pwm_r", "pwm_w", "vbat_mv")
"""The printed columns, in order."""
PWM_TOP = 255
"""PWM compare value at full duty (8-bit timer)."""
FLIPPED_GYRO_AXIS = "gy"
"""The gyro axis the firmware prints with the opposite sign."""


@dataclass(frozen=True)
class FirmwareRun:
    """One simulated robot's run: what it was, and the rows the firmware saw."""

    robot: dict[str, float]
    """Dotted overrides that make this robot (physical and sensor parameters)."""
    rows: np.ndarray
    """Run-log table, one row per control step (true state included, never printed)."""
    calibration: tuple[np.ndarray, np.ndarray]
    """The estimator's level calibration ``(level_offset [rad], gyro_offset [rad/s])``."""
    push_t_s: float
    fell_at_s: float | None


def built_robot(rng: np.random.Generator, base: Params | None = None) -> dict[str, float]:
    """Dotted overrides of a robot as built: each :data:`BUILD_SPREAD` parameter drawn
    uniform in ± its relative half-width around ``base`` (Table I by default).

    The body's own moments (J_br - J_r/2 about pitch, J_bw - J_w/2 about roll, and the
    yaw moment) scale by one common factor; the drawn J_r and J_w move J_br and J_bw by
    half their change (:data:`twin.params.COUPLINGS`, Table I's convention).
    """
    p = base or Params()
    flat = p.flat()

    def draw(name: str) -> float:
        return 1.0 + rng.uniform(-BUILD_SPREAD[name], BUILD_SPREAD[name])

    robot = {name: flat[name] * draw(name) for name in BUILD_SPREAD if name != "body_inertia"}
    body = draw("body_inertia")
    drawn = p.replace(robot).robot  # the body's own moments as in ``base``
    robot["robot.body_rw_pitch_inertia"] = (drawn.body_rw_pitch_inertia
                                            + (body - 1.0) * drawn.body_pitch_inertia)
    robot["robot.body_wheel_roll_inertia"] = (drawn.body_wheel_roll_inertia
                                              + (body - 1.0) * drawn.body_roll_inertia)
    robot["robot.body_yaw_inertia"] = body * drawn.body_yaw_inertia
    return robot


def changed_robot(rng: np.random.Generator, base: Params | None = None) -> dict[str, float]:
    """A robot as built (:func:`built_robot`) with :data:`CHANGE` on top.

    The reaction wheel's mass and moment of inertia grow by the same fraction; Table I's
    J_br (body plus reaction wheel about the pitch axis) contains J_r/2, so it moves by
    half the change of J_r (a heavier wheel plate; :data:`twin.params.COUPLINGS`, applied
    by :meth:`~twin.params.Params.replace`).
    """
    robot = built_robot(rng, base)
    heavier = rng.uniform(*CHANGE["reaction_wheel"])
    friction = rng.uniform(*CHANGE["wheel_friction"])
    built = (base or Params()).replace(robot)
    change = {"robot.rw_mass": robot["robot.rw_mass"] * (1.0 + heavier),
              "robot.rw_inertia": robot["robot.rw_inertia"] * (1.0 + heavier),
              "motor_wheel.viscous_friction":
                  robot["motor_wheel.viscous_friction"] * (1.0 + friction)}
    flat = built.replace(change).flat()
    return {name: flat[name] for name in {**robot, **change}}


def push_scenario(rng: np.random.Generator, params: Params, force_n: float | None = None,
                  release_deg: tuple[float, float] | None = None):
    """Release from a small tilt and one push near :data:`PUSH_T_S` at the reaction
    wheel's height, in a random horizontal direction; returns ``(scenario, push_t_s)``.
    ``force_n``: the push's force instead of a draw from :data:`PUSH_N` (0: no push);
    ``release_deg``: the release's (roll, pitch) [deg] instead of a draw (the draws are
    made either way, so the rest of the run is the same)."""
    from twin.scenario import Impulse, Initial, Scenario

    roll0, pitch0 = np.deg2rad(rng.uniform(-START_TILT_DEG, START_TILT_DEG, 2))
    if release_deg is not None:
        roll0, pitch0 = np.deg2rad(release_deg)
    t = PUSH_T_S + rng.uniform(-PUSH_JITTER_S, PUSH_JITTER_S)
    heading = rng.uniform(0.0, 2.0 * math.pi)
    force = rng.uniform(*PUSH_N) if force_n is None else force_n
    height = params.robot.body_com_height + params.robot.rw_offset
    push = Impulse(kind="force", t=t, duration=PUSH_DURATION_S, magnitude=force,
                   direction=(math.cos(heading), math.sin(heading), 0.0), height=height)
    return Scenario(name="firmware-push", initial=Initial(roll=float(roll0),
                                                          pitch=float(pitch0)),
                    impulses=(push,)), t


def run_robot(robot: dict[str, float], seconds: float, seed: int,
              force_n: float | None = None, release_deg: tuple[float, float] | None = None
              ) -> FirmwareRun:
    """The sensed closed loop of ``robot`` (dotted overrides on Table I plus
    :data:`SENSOR_OVERRIDES`) with the firmware's nominal-model LQR, for ``seconds``;
    ``force_n`` and ``release_deg`` as :func:`push_scenario` takes them.

    A fall (|true roll| or |pitch| past ``run.fall_angle_deg``) does not stop the run at
    once: the firmware stops when its own estimate crosses the fall angle (it lags the
    truth), with its motors off from then on.
    """
    from twin.controllers import make_controller
    from twin.loop import ClosedLoop

    overrides = {**SENSOR_OVERRIDES, **robot}
    params = Params().replace(overrides)
    firmware = Params().replace(SENSOR_OVERRIDES)
    gains = make_controller("lqr", firmware)
    limit = math.radians(params.run.fall_angle_deg)
    stopped = [False]

    def controller(x: np.ndarray) -> np.ndarray:
        i_roll, i_pitch = runlog.STATE_NAMES.index("roll"), runlog.STATE_NAMES.index("pitch")
        if stopped[0] or abs(x[i_roll]) > limit or abs(x[i_pitch]) > limit:
            stopped[0] = True
            return np.zeros(2)
        return gains(x)

    rng = np.random.default_rng([seed, 0xF1A5])
    scenario, push_t = push_scenario(rng, params, force_n, release_deg)
    loop = ClosedLoop(params, controller=controller, seed=seed, scenario=scenario)
    dt = params.timing.control_dt
    fell_at = None
    try:
        assert loop.estimator is not None
        cal = loop.estimator.calibration()
        rows = []
        for k in range(round(seconds / dt)):
            rows.append(loop.step())
            if stopped[0]:
                fell_at = k * dt
                break
    finally:
        loop.close()
    table = np.array(rows, dtype=runlog.DTYPE)
    return FirmwareRun(overrides, table, cal, push_t, fell_at)


def mcu_times_ms(n: int, rng: np.random.Generator, dt_ms: float) -> np.ndarray:
    """The MCU's ``millis()`` at each of ``n`` control steps: its fast crystal, a 1 ms
    clock step at a random row in the middle half, and a late read now and then."""
    k = np.arange(n)
    t = BOOT_MS + np.floor(k * dt_ms * (1.0 + CLOCK_PPM * 1e-6)).astype(np.int64)
    step_at = int(rng.integers(n // 4, max(n // 4 + 1, 3 * n // 4)))
    t[step_at:] += 1
    late = rng.random(n) < LATE_PRINT_P
    late[step_at - 1:step_at + 1] = False  # keep the step a clean 11 ms interval
    late[-2:] = False  # a late last row would look like a step
    return t + late.astype(np.int64)


def firmware_lines(run: FirmwareRun, rng: np.random.Generator,
                   params: Params | None = None) -> list[str]:
    """What the firmware printed for ``run``: banner, header, rows, a cut last line.

    ``params``: the logged robot's parameters (for the IMU scales in the banner; default
    Table I with :data:`SENSOR_OVERRIDES`).
    """
    p = params or Params().replace(SENSOR_OVERRIDES)
    rows = run.rows
    n = len(rows)
    lsb = p.imu.gyro_lsb_per_rad_s
    level, gyro = run.calibration
    sign = {a: (-1 if a == FLIPPED_GYRO_AXIS else 1) for a in ("gx", "gy", "gz")}
    lines = [
        f"UNICYCLE fw 2.3.1 MPU6050 +-{p.imu.gyro_range_dps}dps +-{p.imu.accel_range_g}g "
        f"enc {ENCODER_CPR} cpr pwm {PWM_TOP}",
        f"calib gyro_off {sign['gx'] * gyro[0] * lsb:.1f} {sign['gy'] * gyro[1] * lsb:.1f} "
        f"level {math.degrees(level[0]):.3f} {math.degrees(level[1]):.3f} deg",
        ",".join(HEADER),
    ]
    t_ms = mcu_times_ms(n, rng, p.timing.control_dt_us / 1000.0)
    lost = set(rng.choice(np.arange(1, max(2, n - 1)), size=min(LOST_ROWS, max(0, n - 2)),
                          replace=False).tolist())
    pwm = np.rint(np.clip(np.stack([rows["duty_rw"], rows["duty_wheel"]], 1), -1, 1)
                  * PWM_TOP).astype(int)
    vbat = np.rint(rows["battery_v"] * 1e3 + rng.normal(0.0, BATTERY_ADC_NOISE_MV, n))
    for k in range(n):
        if k in lost:
            continue
        r = rows[k]
        lines.append(
            f"{t_ms[k]},{math.degrees(r['est_roll']):.3f},{math.degrees(r['est_pitch']):.3f},"
            f"{sign['gx'] * r['imu_gx']},{sign['gy'] * r['imu_gy']},{sign['gz'] * r['imu_gz']},"
            f"{r['imu_ax']},{r['imu_ay']},{r['imu_az']},{r['enc_rw']},{r['enc_wheel']},"
            f"{pwm[k, 0]},{pwm[k, 1]},{int(vbat[k])}")
    if run.fell_at_s is not None:
        lines.append(FALL_MARKER)
    else:  # the logger stopped mid-line
        last = lines[-1]
        lines[-1] = last[:len(last) // 2]
    return lines


def write_log(path: str | Path, lines: Sequence[str], cut: bool) -> int:
    """Write printed lines as a serial terminal saves them (LF line ends; ``cut``: the
    last line has none); returns the byte count."""
    data = ("\n".join(lines) + ("" if cut else "\n")).encode("ascii")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return len(data)


KINDS: dict[str, Callable[[np.random.Generator], dict[str, float]]] = {
    "nominal": built_robot,
    "changed": changed_robot,
    "fall": built_robot,
}
"""The shipped logs: which robot each one is."""


def make_log(kind: str, seconds: float, seed: int, robot: dict[str, float] | None = None
             ) -> tuple[FirmwareRun, list[str]]:
    """One firmware log of ``kind`` (:data:`KINDS`): the run and its printed lines.
    ``robot``: dotted overrides of the robot instead of ``kind``'s draw (a population
    of robots with known parameters, :mod:`telemetry.fit_coverage`)."""
    rng = np.random.default_rng([seed, 0xB0B])
    robot = KINDS[kind](rng) if robot is None else robot
    run = run_robot(robot, seconds, seed, force_n=FALL_PUSH_N if kind == "fall" else None)
    return run, firmware_lines(run, np.random.default_rng([seed, 0x5E71A1]))


CALIBRATION_BANNER = (r"calib gyro_off (?P<cal_gyro_x>\S+) (?P<cal_gyro_y>\S+) "
                      r"level (?P<cal_roll>\S+) (?P<cal_pitch>\S+) deg")
"""The pattern of the banner line the firmware prints its level calibration in: gyro
zero-rate offsets in counts of the printed axes, level angles in degrees."""

COLUMN_MAP = f"""\
# Column map of the firmware-style logs (docs/telemetry-format.md, printf CSV logs).
# Printed: {", ".join(HEADER)}, after a two-line boot banner.

[csv]
delimiter = ","

[columns]
ms        = {{ to = "t_us", unit = "ms" }}
roll_deg  = {{ to = "est_roll", unit = "deg", resolution = 0.001 }}   # printed %.3f
pitch_deg = {{ to = "est_pitch", unit = "deg", resolution = 0.001 }}
gx        = {{ to = "imu_gx", unit = "count" }}
gy        = {{ to = "imu_gy", unit = "count", sign = -1 }}   # this board prints y reversed
gz        = {{ to = "imu_gz", unit = "count" }}
ax        = {{ to = "imu_ax", unit = "count" }}
ay        = {{ to = "imu_ay", unit = "count" }}
az        = {{ to = "imu_az", unit = "count" }}
enc_r     = {{ to = "enc_rw", unit = "count" }}
enc_w     = {{ to = "enc_wheel", unit = "count" }}
pwm_r     = {{ to = "duty_rw", unit = "-", scale = {1 / PWM_TOP!r}, resolution = 1 }}  # 1/{PWM_TOP}
pwm_w     = {{ to = "duty_wheel", unit = "-", scale = {1 / PWM_TOP!r}, resolution = 1 }}
vbat_mv   = {{ to = "battery_v", unit = "mV" }}

[sensors]
"encoders.rw_counts_per_rev" = {ENCODER_CPR}
"encoders.wheel_counts_per_rev" = {ENCODER_CPR}

[calibration]   # the boot banner's second line, new at every boot
banner = '{CALIBRATION_BANNER}'
cal_gyro_x = {{ unit = "count" }}
cal_gyro_y = {{ unit = "count", sign = -1 }}   # printed in the board's reversed y, as gy
cal_roll   = {{ unit = "deg" }}
cal_pitch  = {{ unit = "deg" }}
"""
"""The column map a user writes for these logs (``firmware.columns.toml``)."""


def logged_params() -> Params:
    """The twin's parameters with the logged robot's sensors (what the column map's
    ``[sensors]`` table says): the nominal twin a field log is replayed against."""
    return Params().replace({k: v for k, v in SENSOR_OVERRIDES.items()
                             if k.startswith("encoders.")})


def firmware_table(run: FirmwareRun) -> np.ndarray:
    """The run as a run-log table of only what the firmware knew: no true state, duties
    as the PWM steps the motors got (the printed values / 255)."""
    rows = run.rows.copy()
    for s in runlog.STATE_NAMES:
        rows[f"true_{s}"] = np.nan
    for c in ("duty_rw", "duty_wheel"):
        rows[c] = np.rint(np.clip(rows[c], -1.0, 1.0) * PWM_TOP) / PWM_TOP
    return rows


def field_log(kind: str, seconds: float, run: int, schema: str = "firmware",
              robot: dict[str, float] | None = None):
    """One simulated field log of ``kind`` as replay reads it, and the run that made it
    (``(ReplayLog, FirmwareRun)``); ``robot`` as in :func:`make_log`.

    ``schema="firmware"``: the printed CSV decoded through :data:`COLUMN_MAP`;
    ``"run-log"``: the same run as a table in the twin's schema with the firmware's whole
    estimate (:func:`firmware_table`) and the run's level calibration.
    """
    from telemetry.replay.calibration import Calibration
    from telemetry.replay.logs import ReplayLog, apply_column_map, from_table

    fw_run, lines = make_log(kind, seconds, run, robot)
    if schema == "run-log":
        return from_table(firmware_table(fw_run),
                          calibration=Calibration(*fw_run.calibration)), fw_run
    import tomllib

    from telemetry.csvlog import parse_column_map, read_csv_log

    cmap = parse_column_map(tomllib.loads(COLUMN_MAP), "firmware column map")
    rows, stats = read_csv_log(lines, cmap, f"<firmware {kind} {run}>")
    log = ReplayLog(rows, path=f"<firmware {kind} {run}>", decode=stats.to_json(),
                    logged=frozenset(cmap.targets))
    apply_column_map(log, cmap)
    return log, fw_run


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m telemetry.replay.firmware_example",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("out_dir")
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "firmware.columns.toml").write_text(COLUMN_MAP, encoding="utf-8")
    for kind in KINDS:
        run, lines = make_log(kind, args.seconds, args.seed)
        path = out / f"firmware-{kind}.csv"
        size = write_log(path, lines, cut=run.fell_at_s is None)
        fell = f", fell at {run.fell_at_s:.2f} s" if run.fell_at_s is not None else ""
        print(f"{kind}: {len(run.rows)} steps, push at {run.push_t_s:.2f} s{fell}, "
              f"{size} bytes -> {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
