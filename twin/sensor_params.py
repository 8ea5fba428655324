"""Parameters of the sensors, the estimator and the actuator non-idealities.

Sections follow the pattern of :mod:`twin.params` (frozen dataclasses of validated
``param`` fields carrying unit, meaning and source) and are fields of
:class:`twin.params.Params` (``params.imu``, ``params.encoders``, ``params.estimator``,
``params.actuation``).

Sources
-------
``PS``
    InvenSense, *MPU-6000 and MPU-6050 Product Specification*, PS-MPU-6000A-00 rev. 3.4
    (2013), section 6.1 (gyroscope) and 6.2 (accelerometer).
``RM``
    InvenSense, *MPU-6000 and MPU-6050 Register Map and Descriptions*, RM-MPU-6000A-00
    rev. 4.2 (2013), register 26 CONFIG (DLPF_CFG table), registers 27/28 (FS_SEL,
    AFS_SEL).
``paper``
    Neves & Angélico (seed 000): GY-86 IMU, incremental encoders, a 3-cell LiPo battery,
    speeds by "Euler backward approximation with low pass filter" (Sec. II).

Every non-ideality of the actuators is off by default; the IMU and encoder errors are on
(``gy86`` sensors); :meth:`Imu.ideal` and :meth:`Encoders.ideal` give error-free copies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from twin.params import ParameterError, Section, nonnegative, param, positive

GYRO_RANGES_DPS: dict[int, float] = {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}
"""Gyro full scale [deg/s] -> sensitivity [LSB per deg/s] (PS table 6.1, FS_SEL 0..3)."""

ACCEL_RANGES_G: dict[int, float] = {2: 16384.0, 4: 8192.0, 8: 4096.0, 16: 2048.0}
"""Accelerometer full scale [g] -> sensitivity [LSB per g] (PS table 6.2, AFS_SEL 0..3)."""

DLPF_TABLE: dict[int, tuple[float, float, float, float]] = {
    0: (260.0, 0.0, 256.0, 0.98),
    1: (184.0, 2.0, 188.0, 1.9),
    2: (94.0, 3.0, 98.0, 2.8),
    3: (44.0, 4.9, 42.0, 4.8),
    4: (21.0, 8.5, 20.0, 8.3),
    5: (10.0, 13.8, 10.0, 13.4),
    6: (5.0, 19.0, 5.0, 18.6),
}
"""DLPF_CFG -> (accel bandwidth [Hz], accel delay [ms], gyro bandwidth [Hz], gyro delay
[ms]) (RM register 26)."""

BATTERY_MODELS: tuple[str, ...] = ("constant", "lipo3s")


@dataclass(frozen=True)
class Imu(Section):
    """MPU-6050 accelerometer and gyroscope of the GY-86 board.

    White noise per sample is ``density * sqrt(B)`` with B the DLPF bandwidth of the
    chosen ``dlpf_cfg`` (RM register 26), the band the datasheet's density is integrated
    over; samples read at 100 Hz from a >= 1 kHz internal stream are uncorrelated.
    The DLPF's signal delay is modelled as a first-order lag with the datasheet delay as
    time constant. Biases are residuals after a start-up calibration (a real robot
    averages the gyro at rest), drawn once per run, plus a random walk.
    """

    gyro_range_dps: int = param(
        250, "deg/s", "gyro full scale (FS_SEL)", "RM reg. 27 reset value FS_SEL=0; PS 6.1"
    )
    accel_range_g: int = param(
        2, "g", "accelerometer full scale (AFS_SEL)", "RM reg. 28 reset value AFS_SEL=0; PS 6.2"
    )
    dlpf_cfg: int = param(
        0, "-", "digital low-pass setting 0..6", "RM reg. 26 reset value DLPF_CFG=0 (260 Hz)",
        low=0, low_inclusive=True, high=6,
    )
    gyro_noise_density: float = nonnegative(
        0.005, "deg/s/sqrt(Hz)", "gyro rate noise density", "PS 6.1: 0.005 deg/s/rtHz",
        high=10.0,
    )
    accel_noise_density: float = nonnegative(
        400.0, "ug/sqrt(Hz)", "accelerometer noise density", "PS 6.2: 400 ug/rtHz",
        high=1e6,
    )
    gyro_bias_sigma: float = nonnegative(
        0.5, "deg/s",
        "std of the residual constant gyro bias after start-up calibration",
        "assumption; PS 6.1 gives +-20 deg/s initial ZRO before calibration",
        high=100.0,
    )
    gyro_bias_walk: float = nonnegative(
        0.002, "deg/s/sqrt(s)", "gyro bias random walk",
        "assumption: not in PS; order of consumer-MEMS Allan-variance figures",
        high=10.0,
    )
    accel_bias_sigma: float = nonnegative(
        5.0, "mg", "std of the residual constant accelerometer bias after calibration",
        "assumption; PS 6.2 gives +-50 mg (x, y), +-80 mg (z) initial zero-g offset",
        high=1000.0,
    )
    accel_bias_walk: float = nonnegative(
        0.05, "mg/sqrt(s)", "accelerometer bias random walk",
        "assumption: not in PS; order of consumer-MEMS figures",
        high=100.0,
    )
    gyro_scale_tolerance: float = nonnegative(
        0.03, "-", "gyro scale error, drawn uniform in +-tolerance per axis",
        "PS 6.1: sensitivity scale factor tolerance +-3 %",
        high=0.5,
    )
    accel_scale_tolerance: float = nonnegative(
        0.03, "-", "accelerometer scale error, drawn uniform in +-tolerance per axis",
        "PS 6.2: initial calibration tolerance +-3 %",
        high=0.5,
    )
    dlpf_lag: bool = param(
        True, "-", "model the DLPF's signal delay as a first-order lag", "RM reg. 26 delays"
    )
    quantize: bool = param(True, "-", "round to int16 counts (false: exact float counts)",
                           "PS: 16-bit ADCs")
    latency_samples: int = param(
        0, "samples", "transport latency in whole read periods (after the DLPF delay)",
        "assumption: the I2C read completes within the control period",
        low=0, low_inclusive=True, high=100,
    )
    mount_x: float = param(0.0, "m", "IMU position in the body frame, x (travel)",
                           "assumption: on the body's centreline",
                           low=-1.0, low_inclusive=True, high=1.0)
    mount_y: float = param(0.0, "m", "IMU position in the body frame, y (axle)",
                           "assumption: on the body's centreline",
                           low=-1.0, low_inclusive=True, high=1.0)
    mount_z: float = param(
        0.18632, "m", "IMU height above the travel-wheel axle in the body frame",
        "assumption: at the body's centre-of-mass height L (Table I)",
        low=-1.0, low_inclusive=True, high=2.0,
    )
    mount_roll_deg: float = param(0.0, "deg", "sensor frame roll relative to the body",
                                  "assumption: axes aligned with the body",
                                  low=-180.0, low_inclusive=True, high=180.0)
    mount_pitch_deg: float = param(0.0, "deg", "sensor frame pitch relative to the body",
                                   "assumption: axes aligned with the body",
                                   low=-180.0, low_inclusive=True, high=180.0)
    mount_yaw_deg: float = param(0.0, "deg", "sensor frame yaw relative to the body",
                                 "assumption: axes aligned with the body",
                                 low=-180.0, low_inclusive=True, high=180.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.gyro_range_dps not in GYRO_RANGES_DPS:
            raise ParameterError(
                f"gyro_range_dps: must be one of {sorted(GYRO_RANGES_DPS)}, "
                f"got {self.gyro_range_dps!r}"
            )
        if self.accel_range_g not in ACCEL_RANGES_G:
            raise ParameterError(
                f"accel_range_g: must be one of {sorted(ACCEL_RANGES_G)}, "
                f"got {self.accel_range_g!r}"
            )

    # --- derived, SI -------------------------------------------------------------
    @property
    def gyro_lsb_per_rad_s(self) -> float:
        """Gyro sensitivity [LSB per rad/s]."""
        return GYRO_RANGES_DPS[self.gyro_range_dps] * 180.0 / math.pi

    def accel_lsb_per_m_s2(self, g: float) -> float:
        """Accelerometer sensitivity [LSB per m/s^2] for standard gravity ``g``."""
        return ACCEL_RANGES_G[self.accel_range_g] / g

    @property
    def accel_bandwidth_hz(self) -> float:
        """Accelerometer DLPF bandwidth [Hz]."""
        return DLPF_TABLE[self.dlpf_cfg][0]

    @property
    def gyro_bandwidth_hz(self) -> float:
        """Gyro DLPF bandwidth [Hz]."""
        return DLPF_TABLE[self.dlpf_cfg][2]

    @property
    def accel_delay_s(self) -> float:
        """Accelerometer DLPF delay [s]."""
        return DLPF_TABLE[self.dlpf_cfg][1] * 1e-3

    @property
    def gyro_delay_s(self) -> float:
        """Gyro DLPF delay [s]."""
        return DLPF_TABLE[self.dlpf_cfg][3] * 1e-3

    @property
    def gyro_noise_sigma(self) -> float:
        """Gyro white noise per sample [rad/s]: density * sqrt(gyro bandwidth)."""
        return math.radians(self.gyro_noise_density) * math.sqrt(self.gyro_bandwidth_hz)

    def accel_noise_sigma(self, g: float) -> float:
        """Accelerometer white noise per sample [m/s^2]: density * sqrt(accel bandwidth)."""
        return self.accel_noise_density * 1e-6 * g * math.sqrt(self.accel_bandwidth_hz)

    def ideal(self) -> Imu:
        """A copy without noise, bias, scale error, quantization, filter delay or latency."""
        return dataclasses.replace(
            self, gyro_noise_density=0.0, accel_noise_density=0.0, gyro_bias_sigma=0.0,
            gyro_bias_walk=0.0, accel_bias_sigma=0.0, accel_bias_walk=0.0,
            gyro_scale_tolerance=0.0, accel_scale_tolerance=0.0, quantize=False,
            latency_samples=0, dlpf_lag=False,
        )


@dataclass(frozen=True)
class Encoders(Section):
    """Incremental quadrature encoders on the two motors (relative to the body)."""

    rw_counts_per_rev: int = param(
        1320, "count/rev", "reaction wheel encoder counts per gearbox output revolution",
        "assumption: 11-pulse hall encoder in quadrature (44 counts per motor turn) "
        "through a 30:1 gearbox; 12 V / K_e = 121 rpm matches the paper's 118 rpm",
        low=0, high=1 << 24,
    )
    wheel_counts_per_rev: int = param(
        1320, "count/rev", "travel wheel encoder counts per gearbox output revolution",
        "assumption: same motor type as the reaction wheel",
        low=0, high=1 << 24,
    )
    speed_lpf_cutoff_hz: float = nonnegative(
        10.0, "Hz", "first-order low-pass on the backward-Euler speed, 0 disables it",
        "paper Sec. II names the filter, not its cutoff; assumption 10 Hz",
        high=1e4,
    )

    def ideal(self) -> Encoders:
        """A copy with 2^20 counts per revolution and no speed filter."""
        return dataclasses.replace(
            self, rw_counts_per_rev=1 << 20, wheel_counts_per_rev=1 << 20,
            speed_lpf_cutoff_hz=0.0,
        )


@dataclass(frozen=True)
class Estimator(Section):
    """The onboard Kalman estimator. Its covariances are derived from :class:`Imu`."""

    float32: bool = param(
        False, "-", "run the filter in single precision like the firmware",
        "paper Sec. IV: single precision on the FRDM-K64F",
    )
    calibration_s: float = nonnegative(
        1.0, "s", "level calibration before the run: the IMU averaged upright and at rest "
        "gives the accelerometer's zero tilt and the gyro's zero-rate offset; 0 disables",
        "assumption: the firmware calibrates on a level jig at power-up (docs/paper-check.md: the "
        "gyro offset is calibrated at start-up on a real robot)",
        high=60.0,
    )
    warmup_s: float = nonnegative(
        2.0, "s", "time the filter runs on the robot held still at its initial pose "
        "before release (not logged)",
        "assumption: the robot is held at the initial condition, then let go (Sec. V)",
        high=60.0,
    )


@dataclass(frozen=True)
class Actuation(Section):
    """Actuator non-idealities, all off by default."""

    backlash_rw_deg: float = nonnegative(
        0.0, "deg", "reaction wheel gearbox backlash (full band)", "off by default",
        high=180.0,
    )
    backlash_wheel_deg: float = nonnegative(
        0.0, "deg", "travel wheel gearbox backlash (full band)", "off by default",
        high=180.0,
    )
    backlash_stiffness: float = positive(
        300.0, "N m/rad", "gear mesh stiffness outside the backlash band",
        "assumption: 1 N m winds the mesh up by 0.2 deg",
        low=1e-3, high=1e6,
    )
    backlash_damping: float = nonnegative(
        0.5, "N m s/rad", "gear mesh damping outside the backlash band",
        "assumption: damping ratio about 0.5 with the default rotor inertia",
        high=1000.0,
    )
    rotor_inertia: float = positive(
        1e-3, "kg m^2", "motor rotor inertia reflected to the gearbox output",
        "assumption: ~1e-6 kg m^2 rotor times 30^2; used only when backlash > 0",
        low=1e-8, high=1.0,
    )
    deadzone_duty: float = param(
        0.0, "-", "duty magnitude below which the motor gives no torque", "off by default",
        low=0.0, low_inclusive=True, high=0.99,
    )
    delay_samples: int = param(
        0, "samples", "computation delay between estimate and applied duty",
        "off by default",
        low=0, low_inclusive=True, high=100,
    )
    pwm_bits: int = param(
        0, "bit", "PWM resolution, 0 = continuous duty", "off by default",
        low=0, low_inclusive=True, high=24,
    )
    battery_model: str = param(
        "constant", "-", "'constant' (motor supply_voltage) or 'lipo3s' with sag",
        "paper Sec. II: 3-cell LiPo battery",
    )
    battery_capacity_mah: float = positive(
        2200.0, "mAh", "LiPo capacity", "assumption: a common 3S 2200 mAh pack",
        low=1.0, high=1e6,
    )
    battery_resistance: float = nonnegative(
        0.05, "ohm", "pack internal resistance", "assumption: 3 cells of ~15 mOhm plus wiring",
        high=10.0,
    )
    battery_soc: float = param(
        0.9, "-", "initial state of charge", "assumption: a freshly charged pack",
        low=0.0, low_inclusive=True, high=1.0,
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.battery_model not in BATTERY_MODELS:
            raise ParameterError(
                f"battery_model: must be one of {', '.join(BATTERY_MODELS)}, "
                f"got {self.battery_model!r}"
            )
