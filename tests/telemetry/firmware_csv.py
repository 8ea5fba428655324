"""Test helper: a twin run printed the way a firmware prints it, with its column map.

A firmware logs what is cheap to print, not the run-log schema: MCU time in ms, its
onboard roll and pitch estimate in degrees (no rates, no wheel speeds), the raw MPU-6050
gyro x/y and accelerometer counts, the encoder counts of its own gearbox, the PWM
compare value (-255..255) and the battery in mV. This helper runs the twin's sensed
closed loop (GY-86 model, Kalman estimator) on a robot whose encoders count
:data:`ROBOT_CPR` per output turn (not the twin's default), and prints the run so: the
gyro's y axis mounted upside down (printed negated), the time as whole milliseconds, the
angles to 1e-4 degree, the duties as integers of 1/255.

:func:`column_map` writes the map a user would write from docs/telemetry-format.md,
with options to make it wrong the two common ways (the twin's default encoder
resolution; the flipped axis not declared).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.loop import RunResult, simulate
from twin.params import Params

ROBOT_CPR = 1000
"""Encoder counts per output turn of the logging robot (twin default: 1320)."""
PWM_FULL = 255
"""The firmware's PWM compare value at duty 1."""
HEADER = ("time_ms", "roll_deg", "pitch_deg", "gx", "gy", "ax", "ay", "az", "enc_r",
          "enc_w", "pwm_r", "pwm_w", "vbat_mv")


def robot_params() -> Params:
    """The logging robot: Table I with the robot's encoder resolution."""
    return Params().replace({"encoders.rw_counts_per_rev": ROBOT_CPR,
                             "encoders.wheel_counts_per_rev": ROBOT_CPR})


def twin_run(seconds: float = 4.0, seed: int = 3) -> RunResult:
    """The robot's run: the twin's sensed loop (the paper's -5/+5 degree release)."""
    return simulate(robot_params(), seconds=seconds, seed=seed)


def firmware_lines(rows: np.ndarray) -> list[str]:
    """The run as the firmware's printf CSV lines (a header line first)."""
    lines = [",".join(HEADER)]
    for r in rows:
        duty = [round(float(r[k]) * PWM_FULL) for k in ("duty_rw", "duty_wheel")]
        lines.append(",".join([
            str(int(r["t_us"]) // 1000),
            f"{np.degrees(r['est_roll']):.4f}", f"{np.degrees(r['est_pitch']):.4f}",
            str(int(r["imu_gx"])), str(-int(r["imu_gy"])),  # y gyro mounted flipped
            str(int(r["imu_ax"])), str(int(r["imu_ay"])), str(int(r["imu_az"])),
            str(int(r["enc_rw"])), str(int(r["enc_wheel"])),
            str(duty[0]), str(duty[1]), str(round(float(r["battery_v"]) * 1000)),
        ]))
    return lines


def column_map(*, cpr: int | None = ROBOT_CPR, flip_gy: bool = True) -> str:
    """The column map TOML for :func:`firmware_lines`.

    ``cpr=None`` leaves the encoder resolution out (the twin's default applies);
    ``flip_gy=False`` forgets the y gyro's mounting.
    """
    sensors = "" if cpr is None else (
        f'[sensors]\n"encoders.rw_counts_per_rev" = {cpr}\n'
        f'"encoders.wheel_counts_per_rev" = {cpr}\n"imu.gyro_range_dps" = 250\n'
        '"imu.accel_range_g" = 2\n')
    sign = ", sign = -1" if flip_gy else ""
    return f"""[columns]
time_ms   = {{ to = "t_us", unit = "ms" }}
roll_deg  = {{ to = "est_roll", unit = "deg" }}
pitch_deg = {{ to = "est_pitch", unit = "deg" }}
gx        = {{ to = "imu_gx", unit = "count" }}
gy        = {{ to = "imu_gy", unit = "count"{sign} }}
ax        = {{ to = "imu_ax", unit = "count" }}
ay        = {{ to = "imu_ay", unit = "count" }}
az        = {{ to = "imu_az", unit = "count" }}
enc_r     = {{ to = "enc_rw", unit = "count" }}
enc_w     = {{ to = "enc_wheel", unit = "count" }}
pwm_r     = {{ to = "duty_rw", unit = "-", scale = {1 / PWM_FULL!r} }}
pwm_w     = {{ to = "duty_wheel", unit = "-", scale = {1 / PWM_FULL!r} }}
vbat_mv   = {{ to = "battery_v", unit = "mV" }}

{sensors}"""


def write_firmware_log(directory: Path, rows: np.ndarray, **map_options: object
                       ) -> tuple[Path, Path]:
    """Write ``fw.csv`` and ``map.toml`` into ``directory``; returns their paths."""
    log, cmap = directory / "fw.csv", directory / "map.toml"
    log.write_text("\n".join(firmware_lines(rows)) + "\n", encoding="utf-8")
    cmap.write_text(column_map(**map_options), encoding="utf-8")  # type: ignore[arg-type]
    return log, cmap
