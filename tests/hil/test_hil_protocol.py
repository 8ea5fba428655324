"""The frames of firmware in the loop, checked against the general wire encoders."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from telemetry import wire
from telemetry.framing import frame
from telemetry.hil.protocol import (
    ProtocolError,
    boot_frames,
    firmware_header,
    parse_command_frame,
)
from twin import runlog
from twin.controllers import lqr_gain
from twin.params import Params

counts = st.integers(-(1 << 40), 1 << 40)
floats = st.floats(allow_nan=True, width=32)


@settings(max_examples=60, deadline=None)
@given(seq=st.integers(0, 1 << 40), t_us=st.integers(0, 1 << 40),
       imu=st.lists(st.integers(-70000, 70000), min_size=6, max_size=6),
       enc=st.tuples(counts, counts), duty=st.tuples(floats, floats),
       est=st.lists(floats, min_size=6, max_size=6), battery=floats,
       overruns=st.integers(0, 1 << 40), drops=st.integers(0, 1 << 40))
def test_sample_from_fields_is_the_row_encoder(seq, t_us, imu, enc, duty, est, battery,
                                               overruns, drops) -> None:
    # the fast encoder of the sensor frames makes the bytes the run-log encoder makes
    row = runlog.empty(1)[0]
    row["t_us"] = t_us
    for axis, c in zip(runlog.IMU_AXES, imu, strict=True):
        row[f"imu_{axis}"] = c
    row["enc_rw"], row["enc_wheel"] = enc
    for name, d in zip(runlog.INPUT_NAMES, duty, strict=True):
        row[name] = d
    for s, e in zip(runlog.STATE_NAMES, est, strict=True):
        row[f"est_{s}"] = e
    row["battery_v"], row["loop_overruns"], row["tx_drops"] = battery, overruns, drops
    assert wire.encode_sample_fields(seq, t_us, imu, enc, duty, est, battery, overruns,
                                     drops) == wire.encode_sample(row, seq)


def test_header_carries_the_controller_and_the_boot_phase() -> None:
    p = Params()
    info = firmware_header(p)
    np.testing.assert_array_equal(info.gains, lqr_gain(p))
    assert info.control_dt_us == p.timing.control_dt_us
    cal_n, hold_n = boot_frames(p)
    # 1 s on the jig and 2 s held at 100 Hz (twin.sensor_params.Estimator defaults)
    assert (cal_n, hold_n) == (100, 200)
    assert (info.params["cal_n"], info.params["hold_n"]) == (cal_n, hold_n)
    assert info.params[wire.HIL_PROTOCOL_KEY] == 1
    assert len(info.params) <= wire.MAX_HEADER_PARAMS
    # fits a header frame (the encoder raises on too many or too long keys)
    assert wire.encode_header(info, 0, 0).endswith(b"\x00")


@pytest.mark.parametrize(("piece", "reason"), [
    (b"\x05abc", "not a frame"),
    (frame(b"\x02\x01" + bytes(74))[:-1], "expected a command message, got sample"),
    (frame(b"\x03\x01" + bytes(20))[:-1], "command version 1 with 22 bytes"),
    (frame(wire.COMMAND_V1.pack(3, 1, 0, 1, 0, 1, 1, 0, 0, 0, 0, *[math.nan] * 6))[:-1],
     "command with pwm_max 0"),
])
def test_bad_commands_are_named(piece: bytes, reason: str) -> None:
    with pytest.raises(ProtocolError, match=reason):
        parse_command_frame(piece)


def _hil_stream() -> list[bytes]:
    """A hand-built firmware-in-the-loop stream: the twin's header, two sensor frames
    (one on the jig, one running), the firmware's answers and its own header."""
    from telemetry.hil.protocol import command_frame, header_frame, sensor_frame
    from twin.sensing import Reading

    p = Params()
    reading = Reading(np.array([1, 2, 16384, 4, 5, 6]), 10, -20)
    fw_header = wire.encode_header(
        wire.HeaderInfo(10000, "fw", np.zeros((2, 6)),
                        {"cal_roll": 0.01, "cal_pitch": 0.02, "cal_gyro_x": 0.0,
                         "cal_gyro_y": 0.0}), seq=2, t_us=0)
    est = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
    return [header_frame(p), sensor_frame(1, 0, reading, 12.0),
            command_frame(1, wire.STATUS_CALIBRATING, (0, 0), 100, seq=1, t_us=0),
            fw_header, sensor_frame(2, 10000, reading, 12.0),
            command_frame(2, wire.STATUS_ARMED, (50, -25), 100, seq=3, t_us=10000, est=est)]


def test_decoder_pairs_commands_and_keeps_the_firmwares_header() -> None:
    from telemetry.decoder import StreamDecoder

    chunks = _hil_stream()
    dec = StreamDecoder()
    rows = []
    for chunk in chunks:  # one feed per frame, as a journal's records arrive
        dec.feed(chunk)
        rows.append(dec.take_rows())
    dec.finish()
    rows.append(dec.take_rows())
    table = np.concatenate(rows)
    assert table["seq"].tolist() == [2]  # the jig frame is the boot phase: left out
    assert table["duty_rw"].tolist() == [0.5] and table["duty_wheel"].tolist() == [-0.25]
    assert table["est_roll"][0] == np.float32(0.1)
    st = dec.stats
    assert st.boot_frames == 1 and st.commands_unmatched == 0
    assert st.events["seq_reset"].count == 0 and st.events["seq_gap"].count == 0
    assert [h.info.firmware for h in dec.headers] == ["unicycle-twin", "fw"]


def test_decoder_counts_boot_frames_without_keeping_rows() -> None:
    # telemetry info decodes without keeping rows: the boot-phase answer is still counted
    from telemetry.decoder import StreamDecoder

    dec = StreamDecoder(keep_rows=False)
    for chunk in _hil_stream():
        dec.feed(chunk)
    dec.finish()
    assert dec.stats.boot_frames == 1 and dec.stats.commands_unmatched == 0
    assert dec.stats.frames_by_type == {"header": 2, "sample": 2, "command": 2}
