"""Shared fixtures of the firmware-in-the-loop tests: the reference firmware, built with
the compile command docs/hil.md gives."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HIL_DOC = ROOT / "docs" / "hil.md"
MISBEHAVING = Path(__file__).with_name("misbehaving_firmware.py")


def compile_command() -> list[str]:
    """The documented compile command (docs/hil.md, between its compile markers)."""
    text = HIL_DOC.read_text(encoding="utf-8")
    m = re.search(r"<!-- compile-begin -->\n```\w*\n(.*?)\n```\n<!-- compile-end -->", text, re.S)
    assert m, "compile command missing from docs/hil.md"
    return shlex.split(m.group(1))


@pytest.fixture(scope="session")
def firmware(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference firmware, built by the documented command (source paths made
    absolute, output in a temporary folder)."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    out = tmp_path_factory.mktemp("firmware")
    argv = [str(ROOT / a) if a.startswith("examples/") else a for a in compile_command()]
    subprocess.run(argv, cwd=out, check=True)
    exe = out / argv[argv.index("-o") + 1]
    assert exe.is_file()
    return exe
