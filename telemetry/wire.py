"""The telemetry wire format: message types, schema versions, byte layouts, encoders.

Every frame body starts with the same 12-byte common header (little-endian, packed)::

    offset  type     field
    0       uint8    msg_type        MSG_HEADER (0x01) or MSG_SAMPLE (0x02)
    1       uint8    schema_version  layout version of this message type (1)
    2       uint16   flags           reserved: senders write 0, receivers ignore
    4       uint32   seq             +1 for every frame the firmware builds, wraps at 2**32
    8       uint32   t_us            MCU time [us], wraps at 2**32 (71.6 min)

then the message's payload, then the CRC-32 of everything before it, and the whole is
COBS-encoded and ended by 0x00 (:mod:`telemetry.framing`). The byte-level specification
with a C encoder and a test vector is ``docs/telemetry-format.md``.

Versioning rule: a released ``(msg_type, schema_version)`` layout is never changed or
removed; a new layout gets the next version number and an entry in :data:`LAYOUTS`, and
the decoder keeps decoding every version listed there.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from telemetry.framing import frame
from twin.runlog import IMU_AXES, INPUT_NAMES, STATE_NAMES

MSG_HEADER = 0x01
"""Periodic header message: firmware identity, control period, gains, filter parameters."""
MSG_SAMPLE = 0x02
"""One control step's telemetry sample."""
MSG_NAMES: dict[int, str] = {MSG_HEADER: "header", MSG_SAMPLE: "sample"}

SCHEMA_VERSION = 1
"""The version the encoders here write, for both message types."""

U32 = 1 << 32

COMMON = struct.Struct("<BBHII")
"""The 12-byte common header: msg_type, schema_version, flags, seq, t_us."""

COMMON_FIELDS: list[tuple[str, str]] = [
    ("msg_type", "u1"),
    ("schema_version", "u1"),
    ("flags", "<u2"),
    ("seq", "<u4"),
    ("t_us", "<u4"),
]

SAMPLE_V1_DTYPE = np.dtype(
    [
        *COMMON_FIELDS,
        ("imu", "<i2", (6,)),  # raw counts, order IMU_AXES (ax ay az gx gy gz)
        ("enc", "<i4", (2,)),  # encoder counts: reaction wheel, travel wheel
        ("duty", "<f4", (2,)),  # applied duties in [-1, 1], order INPUT_NAMES
        ("est", "<f4", (6,)),  # onboard estimate, order STATE_NAMES, SI units
        ("battery_v", "<f4"),  # battery voltage [V]
        ("loop_overruns", "<u4"),  # cumulative control-loop overruns
        ("tx_drops", "<u4"),  # cumulative frames the firmware could not send
        ("crc", "<u4"),
    ]
)
"""Sample message, schema version 1: 80-byte body including the CRC (packed)."""

HEADER_V1_FIXED = struct.Struct("<BBHII I 16s 12f B")
"""Header message v1 before its parameter list: common header, control_dt_us [us],
firmware id (16 ASCII bytes, NUL-padded), gains K (2x6 float32 row-major: rows
INPUT_NAMES, columns STATE_NAMES), n_params (uint8)."""
HEADER_V1_PARAM = struct.Struct("<12sf")
"""One header parameter: key (12 ASCII bytes, NUL-padded), value (float32)."""
MAX_HEADER_PARAMS = 32
CALIBRATION_KEYS: tuple[str, ...] = ("cal_roll", "cal_pitch", "cal_gyro_x", "cal_gyro_y")
"""Header parameters of the firmware's level calibration: the accelerometer (roll, pitch)
read upright [rad] and the gyro (x, y) zero-rate offsets [rad/s], both in the body frame
(docs/telemetry-format.md, section 2.2). All four or none."""


@dataclass(frozen=True)
class Layout:
    """A released message layout: body size in bytes including the CRC.

    ``size`` is the exact size for fixed layouts; for variable layouts (the header's
    parameter list) it is the minimum, and :func:`body_size_ok` checks the rest.
    """

    msg_type: int
    version: int
    size: int
    variable: bool = False


LAYOUTS: dict[tuple[int, int], Layout] = {
    (MSG_SAMPLE, 1): Layout(MSG_SAMPLE, 1, SAMPLE_V1_DTYPE.itemsize),
    (MSG_HEADER, 1): Layout(MSG_HEADER, 1, HEADER_V1_FIXED.size + 4, variable=True),
}
"""Every released layout. Never remove an entry: old logs must keep decoding."""

SAMPLE_DTYPES: dict[int, np.dtype] = {1: SAMPLE_V1_DTYPE}
"""Structured dtype of each released sample version."""


def body_size_ok(msg_type: int, version: int, body: bytes) -> bool:
    """Whether a CRC-checked body (CRC included) has the length its layout requires."""
    lay = LAYOUTS[(msg_type, version)]
    n = len(body)
    if not lay.variable:
        return n == lay.size
    if n < lay.size:
        return False
    count = body[HEADER_V1_FIXED.size - 1]
    return count <= MAX_HEADER_PARAMS and n == lay.size + count * HEADER_V1_PARAM.size


@dataclass(frozen=True)
class HeaderInfo:
    """What a header message carries: the firmware's configuration.

    Attributes
    ----------
    control_dt_us
        Control period [us].
    firmware
        Firmware identity, at most 16 ASCII characters.
    gains
        State-feedback gain K, shape (2, 6): rows ``INPUT_NAMES`` (duty_rw, duty_wheel),
        columns ``STATE_NAMES``; u = -K x with x in SI units and u in duty.
    params
        Filter and sensor parameters by name (keys at most 12 ASCII characters), e.g.
        ``acc_lsb_g`` (counts per g), ``gyro_lsb_dps`` (counts per deg/s),
        ``enc_cpr_rw``, ``enc_cpr_whl`` (counts per rev), ``kf_q``, ``kf_r``, and the
        level calibration :data:`CALIBRATION_KEYS`.
    """

    control_dt_us: int = 10000
    firmware: str = ""
    gains: np.ndarray = field(default_factory=lambda: np.zeros((2, 6)))
    params: Mapping[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, object]:
        """A JSON-ready dict (gains as nested lists keyed by input and state names)."""
        return {
            "control_dt_us": self.control_dt_us,
            "firmware": self.firmware,
            "gains": {
                u: dict(zip(STATE_NAMES, map(float, row), strict=True))
                for u, row in zip(INPUT_NAMES, np.asarray(self.gains), strict=True)
            },
            "params": {k: float(v) for k, v in self.params.items()},
        }


def _ascii(text: str, size: int, what: str) -> bytes:
    raw = text.encode("ascii")
    if len(raw) > size or b"\x00" in raw:
        raise ValueError(f"{what} {text!r}: at most {size} ASCII characters, no NUL")
    return raw.ljust(size, b"\x00")


def header_body(info: HeaderInfo, seq: int, t_us: int) -> bytes:
    """The body (without CRC) of a header message v1."""
    gains = np.asarray(info.gains, dtype=float)
    if gains.shape != (2, 6):
        raise ValueError(f"gains must have shape (2, 6), got {gains.shape}")
    if len(info.params) > MAX_HEADER_PARAMS:
        raise ValueError(f"at most {MAX_HEADER_PARAMS} header parameters")
    head = HEADER_V1_FIXED.pack(
        MSG_HEADER, 1, 0, seq % U32, t_us % U32, int(info.control_dt_us),
        _ascii(info.firmware, 16, "firmware"), *gains.ravel().tolist(), len(info.params),
    )
    params = b"".join(
        HEADER_V1_PARAM.pack(_ascii(k, 12, "parameter key"), float(v))
        for k, v in info.params.items()
    )
    return head + params


def encode_header(info: HeaderInfo, seq: int, t_us: int) -> bytes:
    """The wire bytes of a header message v1 (framed, delimiter included)."""
    return frame(header_body(info, seq, t_us))


def parse_header(body: bytes) -> tuple[int, int, HeaderInfo]:
    """``(seq, t_us, info)`` of a checked header body (CRC included, length checked)."""
    fixed = HEADER_V1_FIXED.unpack_from(body)
    seq, t_us, dt_us, fw = fixed[3], fixed[4], fixed[5], fixed[6]
    gains = np.array(fixed[7:19], dtype=float).reshape(2, 6)
    params: dict[str, float] = {}
    for i in range(fixed[19]):
        key, value = HEADER_V1_PARAM.unpack_from(body, HEADER_V1_FIXED.size + i * 16)
        params[key.rstrip(b"\x00").decode("ascii", "replace")] = value
    firmware = fw.rstrip(b"\x00").decode("ascii", "replace")
    return seq, t_us, HeaderInfo(dt_us, firmware, gains, params)


def sample_array(rows: np.ndarray, seq: np.ndarray) -> np.ndarray:
    """Run-log rows as sample-v1 records (CRC field left 0), vectorized.

    Parameters
    ----------
    rows
        Run-log table (``twin.runlog.DTYPE``); uses t_us, imu_*, enc_*, duty_*, est_*,
        battery_v, loop_overruns, tx_drops.
    seq
        Frame sequence numbers, one per row.

    Integers wrap to their wire width (t_us and seq mod 2**32, encoders as int32) and
    IMU counts are clipped to the int16 range.
    """
    rows = np.atleast_1d(rows)
    out = np.zeros(len(rows), dtype=SAMPLE_V1_DTYPE)
    out["msg_type"] = MSG_SAMPLE
    out["schema_version"] = 1
    out["seq"] = np.asarray(seq, dtype=np.int64) % U32
    out["t_us"] = rows["t_us"].astype(np.int64) % U32
    for i, a in enumerate(IMU_AXES):
        out["imu"][:, i] = np.clip(rows[f"imu_{a}"], -32768, 32767)
    for i, name in enumerate(("enc_rw", "enc_wheel")):
        out["enc"][:, i] = (rows[name].astype(np.int64) % U32).astype(np.uint32).view(np.int32)
    for i, name in enumerate(INPUT_NAMES):
        out["duty"][:, i] = rows[name]
    for i, s in enumerate(STATE_NAMES):
        out["est"][:, i] = rows[f"est_{s}"]
    out["battery_v"] = rows["battery_v"]
    out["loop_overruns"] = rows["loop_overruns"].astype(np.int64) % U32
    out["tx_drops"] = rows["tx_drops"].astype(np.int64) % U32
    return out


def encode_samples(rows: np.ndarray, seq: np.ndarray) -> list[bytes]:
    """The wire bytes of one sample frame per run-log row (framed, delimiters included)."""
    recs = sample_array(rows, seq)
    raw = recs.tobytes()
    n = SAMPLE_V1_DTYPE.itemsize - 4
    size = SAMPLE_V1_DTYPE.itemsize
    return [frame(raw[i * size : i * size + n]) for i in range(len(recs))]


SAMPLE_V1 = struct.Struct("<BBHII 6h 2i 2f 6f f I I")
"""Sample message v1 before its CRC, as a ``struct`` (the layout of
:data:`SAMPLE_V1_DTYPE`), for encoding one frame without building a record."""


def encode_sample_fields(seq: int, t_us: int, imu: tuple[int, ...], enc: tuple[int, int],
                         duty: tuple[float, float], est: tuple[float, ...],
                         battery_v: float, loop_overruns: int = 0, tx_drops: int = 0) -> bytes:
    """The wire bytes of one sample frame from its fields (the bytes
    :func:`encode_sample` makes of a row with these values, at a fraction of the cost).

    ``seq``, ``t_us`` and the counters wrap to 32 bits, the encoder counts to int32, the
    IMU counts are clipped to int16, as :func:`sample_array` does.
    """
    imu16 = [min(32767, max(-32768, int(c))) for c in imu]
    enc32 = [((int(c) + (1 << 31)) % U32) - (1 << 31) for c in enc]
    return frame(SAMPLE_V1.pack(MSG_SAMPLE, 1, 0, seq % U32, t_us % U32, *imu16, *enc32,
                                *duty, *est, battery_v, loop_overruns % U32, tx_drops % U32))


def encode_sample(row: np.void | np.ndarray, seq: int) -> bytes:
    """The wire bytes of one sample frame for one run-log row."""
    return encode_samples(np.atleast_1d(np.asarray(row)), np.array([seq]))[0]


# --- firmware in the loop: the command message (firmware -> twin) ----------------------

MSG_COMMAND = 0x03
"""The firmware's answer to one sensor frame in the loop (``twin hil``)."""
MSG_NAMES[MSG_COMMAND] = "command"

COMMAND_V1 = struct.Struct("<BBHII I I hh H H 6f")
"""Command message v1 before its CRC: common header (seq = the firmware's own frame
counter, t_us = the sim time of the answered frame), ``answers`` (uint32, seq of the
sensor frame answered), ``status`` (uint32, :data:`STATUS_BITS`), ``pwm`` (int16 x 2:
reaction wheel, travel wheel, in the firmware's units), ``pwm_max`` (uint16 > 0, the
full scale: duty = pwm / pwm_max), reserved (uint16, 0), ``est`` (float32 x 6, the
firmware's estimate in STATE_NAMES order, NaN where it has none)."""

STATUS_ARMED = 0x1
"""The duties are meant to drive the motors (clear: motors off)."""
STATUS_CALIBRATING = 0x2
"""Still in its boot phase (level calibration or hold)."""
STATUS_FAULT = 0x4
"""The firmware detected a fault of its own and wants the motors off."""
STATUS_BITS: dict[str, int] = {"armed": STATUS_ARMED, "calibrating": STATUS_CALIBRATING,
                               "fault": STATUS_FAULT}

HIL_PROTOCOL_KEY = "hil_proto"
"""Header parameter the twin sets when it talks to a firmware in the loop (value: the
protocol version, 1); a decoder seeing it pairs commands with the frames they answer."""

LAYOUTS[(MSG_COMMAND, 1)] = Layout(MSG_COMMAND, 1, COMMAND_V1.size + 4)


@dataclass(frozen=True)
class Command:
    """One decoded command message (docs/telemetry-format.md, section 2.3).

    Attributes
    ----------
    seq, t_us
        The firmware's frame counter and the sim time [us] it answers for.
    answers
        ``seq`` of the sensor frame this command answers.
    status
        Bit field, :data:`STATUS_BITS`.
    pwm
        Duties in the firmware's integer units (reaction wheel, travel wheel).
    pwm_max
        Full scale of ``pwm``; 0 is invalid (:func:`parse_command` rejects it).
    est
        The firmware's estimate, (6,) in ``STATE_NAMES`` order, NaN where not reported.
    """

    seq: int
    t_us: int
    answers: int
    status: int
    pwm: tuple[int, int]
    pwm_max: int
    est: tuple[float, ...] = (float("nan"),) * 6

    @property
    def duties(self) -> tuple[float, float]:
        """Duties in [-1, 1] (pwm / pwm_max; a pwm beyond full scale is clipped)."""
        return tuple(max(-1.0, min(1.0, p / self.pwm_max)) for p in self.pwm)  # type: ignore[return-value]

    @property
    def armed(self) -> bool:
        return bool(self.status & STATUS_ARMED)


def command_body(cmd: Command) -> bytes:
    """The body (without CRC) of a command message v1."""
    return COMMAND_V1.pack(MSG_COMMAND, 1, 0, cmd.seq % U32, cmd.t_us % U32,
                           cmd.answers % U32, cmd.status % U32, *cmd.pwm, cmd.pwm_max, 0,
                           *cmd.est)


def encode_command(cmd: Command) -> bytes:
    """The wire bytes of a command message v1 (framed, delimiter included)."""
    return frame(command_body(cmd))


def parse_command(body: bytes) -> Command:
    """A checked command body (CRC included, length checked) as a :class:`Command`.

    Raises
    ------
    ValueError
        ``pwm_max`` is 0 (the duties would be undefined).
    """
    f = COMMAND_V1.unpack_from(body)
    if f[9] == 0:
        raise ValueError("command with pwm_max 0")
    return Command(f[3], f[4], f[5], f[6], (f[7], f[8]), f[9], tuple(f[11:17]))
