"""The documented test vector: the docs' C encoder makes it, the Python decoder reads it."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from telemetry import wire
from telemetry.decoder import decode_bytes
from twin import runlog

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "telemetry-format.md"
DATA = ROOT / "tests" / "data" / "telemetry"


def _block(name: str) -> str:
    text = DOC.read_text(encoding="utf-8")
    m = re.search(rf"<!-- {name}-begin -->\n```\w*\n(.*?)```\n<!-- {name}-end -->", text, re.S)
    assert m, f"{name} block missing from {DOC}"
    return m.group(1)


def doc_vector() -> bytes:
    return bytes.fromhex(_block("test-vector"))


def test_docs_vector_is_the_committed_golden_file() -> None:
    assert doc_vector() == bytes.fromhex((DATA / "vector_v1.hex").read_text())


def test_decode_docs_vector() -> None:
    # expected values: the table in docs/telemetry-format.md section 7 (inputs of the C program)
    rows, dec = decode_bytes(doc_vector())
    assert dec.stats.frames == 3 and dec.stats.rejected == 0
    assert dec.stats.events["seq_gap"].count == 0
    (hdr,) = dec.headers
    assert (hdr.seq, hdr.t_us, hdr.info.control_dt_us, hdr.info.firmware) == (
        0, 1_000_000, 10_000, "fw-1.0")
    np.testing.assert_array_equal(
        hdr.info.gains, [[-0.5, -20, -2.5, 0, 0, 0], [0, 0, 0, -0.25, -30, -3]])
    assert dict(hdr.info.params) == {"acc_lsb_g": 16384.0, "gyro_lsb_dps": 131.0}
    assert rows.dtype == runlog.DTYPE
    assert rows["seq"].tolist() == [1, 2]
    assert rows["t_us"].tolist() == [1_000_000, 1_010_000]
    imu = np.column_stack([rows[f"imu_{a}"] for a in ("ax", "ay", "az", "gx", "gy", "gz")])
    assert imu.tolist() == [[-512, 256, 16384, -131, 262, 0], [0, 256, 16384, -131, 262, 0]]
    assert rows["enc_rw"].tolist() == [1440, -1] and rows["enc_wheel"].tolist() == [-720, -720]
    assert rows["duty_rw"].tolist() == [0.25, 0.25] and rows["duty_wheel"].tolist() == [-0.5, -0.5]
    # float32 on the wire: compare with float32 rounding of the documented decimal
    assert rows["est_roll"][0] == np.float32(-0.0872665)
    assert rows["est_rw_speed"][0] == 12.5 and rows["battery_v"][1] == 11.75
    assert rows["tx_drops"].tolist() == [0, 3]
    assert np.isnan(rows["true_roll"]).all() and np.isnan(rows["torque_rw"]).all()


def test_python_encoder_reproduces_docs_vector() -> None:
    rows, dec = decode_bytes(doc_vector())
    hdr = dec.headers[0]
    again = wire.encode_header(hdr.info, hdr.seq, hdr.t_us) + b"".join(
        wire.encode_samples(rows, rows["seq"]))
    assert again == doc_vector()


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_docs_c_encoder_builds_the_vector(tmp_path: Path) -> None:
    (tmp_path / "tlm_encoder.c").write_text(_block("c-encoder"))
    shutil.copy(DATA / "vector_main.c", tmp_path / "vector_main.c")
    exe = tmp_path / "vector"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                    "-o", str(exe), "vector_main.c"], cwd=tmp_path, check=True)
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    assert bytes.fromhex(out) == doc_vector()


DOC_COMMAND = wire.Command(1, 1_000_000, 1, wire.STATUS_ARMED, (750, -1500), 3000,
                           (12.5, -0.0872665, 0.25, 3.0, 0.0872665, -0.125))
"""The command of docs/telemetry-format.md section 7 (the inputs of command_main.c)."""


def test_docs_command_vector_is_the_committed_golden_file() -> None:
    assert bytes.fromhex(_block("command-vector")) == bytes.fromhex(
        (DATA / "vector_command_v1.hex").read_text())


def test_python_encodes_the_docs_command_vector() -> None:
    assert wire.encode_command(DOC_COMMAND) == bytes.fromhex(_block("command-vector"))


def test_decoder_fills_the_answered_row_from_the_command() -> None:
    # the command answers sample 1: its duties 750/3000 and -1500/3000 and its estimate
    # replace that row's; sample 2 keeps its own
    stream = doc_vector() + bytes.fromhex(_block("command-vector"))
    rows, dec = decode_bytes(stream)
    assert dec.stats.frames_by_type["command"] == 1 and dec.stats.commands_unmatched == 0
    assert dec.stats.events["seq_reset"].count == 0  # commands keep out of the seq checks
    assert rows["duty_rw"].tolist() == [0.25, 0.25]
    assert rows["duty_wheel"].tolist() == [-0.5, -0.5]
    assert rows["est_roll"][0] == np.float32(-0.0872665)


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_docs_c_decodes_the_vector_and_builds_the_command(tmp_path: Path) -> None:
    (tmp_path / "tlm_encoder.c").write_text(_block("c-encoder"))
    shutil.copy(DATA / "command_main.c", tmp_path / "command_main.c")
    exe = tmp_path / "command"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                    "-o", str(exe), "command_main.c"], cwd=tmp_path, check=True)
    out = subprocess.run([str(exe)], input=_block("test-vector"), check=True,
                         capture_output=True, text=True).stdout.splitlines()
    # what the Python decoder reads from the same bytes (test_decode_docs_vector)
    assert out[0] == ("header 0 1000000 10000 fw-1.0 -0.5 -20 -2.5 0 0 0 0 0 0 -0.25 -30 -3 "
                      "acc_lsb_g=16384 gyro_lsb_dps=131")
    assert out[1] == "sample 1 1000000 -512 256 16384 -131 262 0 1440 -720 11.75"
    assert out[2] == "sample 2 1010000 0 256 16384 -131 262 0 -1 -720 11.75"
    assert bytes.fromhex(" ".join(out[3:])) == bytes.fromhex(_block("command-vector"))


def test_firmware_example_carries_the_docs_c_code() -> None:
    # the reference firmware includes examples/firmware/tlm.c: the same code as the docs
    assert (ROOT / "examples" / "firmware" / "tlm.c").read_text() == _block("c-encoder")


def test_every_released_layout_has_a_golden_decode() -> None:
    # versioning rule: every released (type, version) stays decodable; v1 is in the
    # vector, the command in the command vector
    stream = doc_vector() + bytes.fromhex(_block("command-vector"))
    _, dec = decode_bytes(stream)
    seen = {(wire.MSG_HEADER, 1)} if dec.headers else set()
    if dec.stats.frames_by_type.get("sample"):
        seen.add((wire.MSG_SAMPLE, 1))
    if dec.stats.frames_by_type.get("command"):
        seen.add((wire.MSG_COMMAND, 1))
    assert seen == set(wire.LAYOUTS)
