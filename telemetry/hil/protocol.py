"""What the twin sends a firmware in the loop, and how its answers are checked.

Sequence (docs/hil.md): a 0x00, one header frame (seq 0) with the firmware's
configuration, then one sensor frame per control period (seq 1, 2, …; ``t_us`` the sim
time, ``(seq - 1)`` control periods), each answered by exactly one command frame that
echoes its seq in ``answers``. The first ``cal_n`` sensor frames are read on the level
jig, the next ``hold_n`` with the robot held still at its initial pose; the run follows.
"""

from __future__ import annotations

import math

from telemetry import wire
from telemetry.framing import unframe
from twin.controllers import lqr_gain
from twin.encoders import SpeedEstimator
from twin.estimator import Estimator, axis_noise
from twin.params import Params
from twin.sensing import Reading

PROTOCOL_VERSION = 1
FIRMWARE_ID = "unicycle-twin"
"""The ``firmware`` field of the twin's header: who built it."""

_NAN6 = (math.nan,) * 6
_NAN2 = (math.nan,) * 2


class ProtocolError(ValueError):
    """A frame from the firmware that is not a valid command (the message says why)."""


def boot_frames(params: Params) -> tuple[int, int]:
    """Sensor frames of the boot phase: (on the level jig, held at the initial pose).

    The twin's closed loop takes these readings at start-up
    (:meth:`twin.loop.ClosedLoop._calibrate`, its warm-up) from
    ``params.estimator.calibration_s`` and ``warmup_s``.
    """
    dt = params.timing.control_dt
    return (round(params.estimator.calibration_s / dt), round(params.estimator.warmup_s / dt))


def firmware_header(params: Params) -> wire.HeaderInfo:
    """The configuration the twin sends the firmware: gains, filter and sensor constants.

    Everything a firmware needs to run the paper's estimator and DLQR on these
    parameters (docs/hil.md, "Configuration"), so no constant is copied by hand:
    ``K`` is the ``lqr`` controller's gain (:func:`twin.controllers.lqr_gain`); the parameters
    are the protocol version, the boot phase's frame counts, the counts-to-SI matrices of
    the IMU (body frame; mounting rotation over LSB size, as :class:`twin.estimator.
    Estimator` converts), the Kalman covariances (:func:`twin.estimator.axis_noise`),
    the encoders' counts per revolution and the speed low-pass's keep factor.
    """
    cal_n, hold_n = boot_frames(params)
    est = Estimator(params)
    per_count = est.body_si_per_count
    noise = axis_noise(params)
    enc = params.encoders
    keep = SpeedEstimator(enc.rw_counts_per_rev, params.timing.control_dt,
                          enc.speed_lpf_cutoff_hz).keep
    values: dict[str, float] = {
        wire.HIL_PROTOCOL_KEY: PROTOCOL_VERSION,
        "cal_n": cal_n,
        "hold_n": hold_n,
        "kf_q_angle": noise.q_angle,
        "kf_q_bias": noise.q_bias,
        "kf_r": noise.r_angle,
        "kf_p0_bias": noise.p0_bias,
        "enc_cpr_rw": enc.rw_counts_per_rev,
        "enc_cpr_whl": enc.wheel_counts_per_rev,
        "spd_keep": keep,
    }
    for block, name in ((0, "acc"), (3, "gyr")):
        for i in range(3):
            for j in range(3):
                values[f"{name}_m{i}{j}"] = float(per_count[block + i, block + j])
    return wire.HeaderInfo(params.timing.control_dt_us, FIRMWARE_ID, lqr_gain(params), values)


def header_frame(params: Params) -> bytes:
    """The wire bytes the twin starts with: a 0x00, then the header frame (seq 0, t 0)."""
    return b"\x00" + wire.encode_header(firmware_header(params), 0, 0)


def sensor_frame(seq: int, t_us: int, reading: Reading, battery_v: float) -> bytes:
    """One sensor frame: a sample message with the readings (duty and estimate NaN,
    counters 0: those are the firmware's to report)."""
    return wire.encode_sample_fields(seq, t_us, reading.imu.tolist(),
                                     (reading.enc_rw, reading.enc_wheel), _NAN2, _NAN6,
                                     battery_v)


def parse_firmware_frame(piece: bytes) -> wire.Command | wire.HeaderInfo:
    """A command, or a header with the firmware's own configuration, from one delimited
    piece of the firmware's bytes (delimiter removed).

    Raises
    ------
    ProtocolError
        Not valid COBS, a CRC mismatch, neither a command message v1 nor a valid header,
        a wrong length or a zero ``pwm_max``.
    """
    try:
        body = unframe(piece)
    except ValueError as exc:
        raise ProtocolError(f"not a frame ({exc})") from None
    if body[:2] == bytes([wire.MSG_HEADER, 1]):
        if not wire.body_size_ok(wire.MSG_HEADER, 1, body + b"\0\0\0\0"):
            raise ProtocolError(f"header with {len(body)} bytes: not a valid header v1")
        return wire.parse_header(body)[2]
    return _command(body)


def parse_command_frame(piece: bytes) -> wire.Command:
    """A command from one delimited piece of the firmware's bytes (delimiter removed).

    Raises
    ------
    ProtocolError
        Not valid COBS, a CRC mismatch, not a command message v1, a wrong length or a
        zero ``pwm_max``.
    """
    try:
        body = unframe(piece)
    except ValueError as exc:
        raise ProtocolError(f"not a frame ({exc})") from None
    return _command(body)


def _command(body: bytes) -> wire.Command:
    if len(body) < 2 or body[0] != wire.MSG_COMMAND:
        kind = wire.MSG_NAMES.get(body[0], f"type 0x{body[0]:02x}") if body else "empty"
        raise ProtocolError(f"expected a command message, got {kind}")
    if body[1] != 1 or len(body) + 4 != wire.LAYOUTS[(wire.MSG_COMMAND, 1)].size:
        raise ProtocolError(f"command version {body[1]} with {len(body)} bytes: expected "
                            f"version 1 with {wire.COMMAND_V1.size}")
    try:
        return wire.parse_command(body)
    except ValueError as exc:
        raise ProtocolError(str(exc)) from None


def command_frame(answers: int, status: int, pwm: tuple[int, int], pwm_max: int,
                  seq: int, t_us: int, est: tuple[float, ...] = _NAN6) -> bytes:
    """The wire bytes of a command (for Python firmwares and tests)."""
    return wire.encode_command(wire.Command(seq, t_us, answers, status, pwm, pwm_max, est))
