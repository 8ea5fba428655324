"""``telemetry replay --gui``: the replay's window watched in PyBullet's window, the logged
robot's rebuilt attitude as a ghost beside the twin.

The poses are checked in a DIRECT client everywhere; the window itself opens under a
virtual X display (Xvfb) when one is installed, and those tests are skipped otherwise
(as ``tests/test_gui.py``'s). Expected attitudes are the replay's aligned table (the
rows the window shows), measured attitudes what PyBullet reads back from the drawn
bodies.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from telemetry.replay import from_table, replay
from telemetry.replay.gui import DEFAULT_SECONDS, check_window, watch
from telemetry.replay.report import ghost_rows, ghost_tables
from twin import kinematics
from twin.gui import GHOST_SIDE, GhostWindow
from twin.loop import simulate
from twin.params import Params
from twin.simulation import DisplayError
from twin.urdf import BODY_LINK
from twin.video import GHOST_RGBA, Poses, robot_height

ROOT = Path(__file__).resolve().parents[2]
LOG = ROOT / "examples" / "logs" / "firmware-nominal.csv"
COLUMNS = ROOT / "examples" / "logs" / "firmware.columns.toml"
needs_xvfb = pytest.mark.skipif(shutil.which("Xvfb") is None,
                                reason="no Xvfb (virtual X display)")


@pytest.fixture(scope="module")
def estimator_replay():
    return replay(from_table(simulate(seconds=1.0).rows), "estimator", Params())


def body_attitude(client, body: int, link: int) -> tuple[float, float]:
    """The paper's roll and pitch [rad] of a drawn robot's body link, read back from
    PyBullet (its base is the travel wheel, turned by the wheel's angle)."""
    orientation = client.getLinkState(body, link)[1]
    roll, pitch, _yaw = kinematics.euler_from_rows(client.getMatrixFromQuaternion(orientation))
    return roll, pitch


def test_the_ghost_and_the_twin_stand_side_by_side_at_their_own_attitudes(estimator_replay):
    result = estimator_replay
    rows = ghost_rows(result, (0.2, 0.8))
    ghost, robot = ghost_tables(result, rows)
    params = Params()
    window = GhostWindow(params, gui=False)  # the window's world, headless
    try:
        c, link = window.sim.client, window.sim.links[BODY_LINK]
        assert window.ghost != window.robot
        colours = {tuple(shape[7]) for shape in c.getVisualShapeData(window.ghost)}
        assert colours == {GHOST_RGBA}  # every link pale
        poses = (Poses.of(ghost, params), Poses.of(robot, params))
        t = result.table
        gaps = []
        for i, row in enumerate(rows):
            window.show(*poses, i)
            for body, side in ((window.ghost, "real"), (window.robot, "twin")):
                roll, pitch = body_attitude(c, body, link)
                assert roll == pytest.approx(t[f"{side}.roll"][row], abs=1e-9)
                assert pitch == pytest.approx(t[f"{side}.pitch"][row], abs=1e-9)
            ghost_at = c.getBasePositionAndOrientation(window.ghost)[0]
            twin_at = c.getBasePositionAndOrientation(window.robot)[0]
            # beside: GHOST_SIDE robot heights along -y, give or take the axles' sway
            # with roll ((R_w - r) sin(roll), under a millimetre here)
            assert twin_at[1] - ghost_at[1] == pytest.approx(
                GHOST_SIDE * robot_height(params), abs=2e-3)
            gaps.append(abs(t["real.roll"][row] - t["twin.roll"][row]))
        # the two tables differ by far more than the tolerance, so a ghost drawn at the
        # twin's attitude (or the other way round) fails above
        assert max(gaps) > 1e-4
    finally:
        window.close()


def test_the_window_is_the_ghost_window_or_the_first_seconds(estimator_replay):
    assert check_window(estimator_replay) == (0.0, DEFAULT_SECONDS)
    assert check_window(estimator_replay, (0.2, 0.6)) == (0.2, 0.6)
    with pytest.raises(ValueError, match="gui: expected START < END"):
        check_window(estimator_replay, (0.6, 0.2))
    with pytest.raises(ValueError, match="gui: the window 5-6 s holds fewer than two rows"):
        check_window(estimator_replay, (5.0, 6.0))


def test_without_a_display_watching_says_so_and_suggests_the_gif(estimator_replay,
                                                                 monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(DisplayError, match=r"DISPLAY is not set.*--ghost START END"):
        watch(estimator_replay)


def test_without_a_display_the_command_fails_at_once_in_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["PYTHONPATH"] = str(ROOT)
    out = tmp_path / "report"
    proc = subprocess.run([sys.executable, "-m", "telemetry", "replay", str(LOG),
                           "--columns", str(COLUMNS), "--mode", "plant", "--gui",
                           "--out", str(out)],
                          capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("telemetry replay: --gui needs a display: no X display")
    assert "--ghost START END" in lines[0]
    assert not out.exists()  # checked before the replay ran


def test_a_replay_without_gui_never_loads_the_window(tmp_path):
    code = textwrap.dedent(f"""
        import sys
        from telemetry.cli import main
        rc = main(["replay", {str(LOG)!r}, "--columns", {str(COLUMNS)!r}, "--mode",
                   "plant", "--end", "1", "--no-progress", "--out", {str(tmp_path)!r}])
        print(rc, [m for m in ("twin.gui", "telemetry.replay.gui") if m in sys.modules])
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=ROOT)
    rc, loaded = proc.stdout.split(None, 1)
    assert rc in ("0", "4"), proc.stderr[-2000:]  # ran (1 s of log may fail a gate)
    assert loaded.strip() == "[]"


def test_the_help_names_the_default_window():
    proc = subprocess.run([sys.executable, "-m", "telemetry", "replay", "--help"],
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=ROOT)
    assert f"the first {DEFAULT_SECONDS:g} s" in " ".join(proc.stdout.split())


WATCH = """
import json, sys
import telemetry
from twin.urdf import BODY_LINK

log = telemetry.open_log(sys.argv[1], columns=sys.argv[2])
result = telemetry.replay(log, "plant", start_s=7.0, end_s=9.0)
result.write_report(sys.argv[3])
frames = []

def record(row, window):
    c, link = window.sim.client, window.sim.links[BODY_LINK]
    frames.append({"row": row, "bodies": c.getNumBodies(),
                   "ghost": c.getMatrixFromQuaternion(c.getLinkState(window.ghost, link)[1]),
                   "twin": c.getMatrixFromQuaternion(c.getLinkState(window.robot, link)[1]),
                   "ghost_rgba": [s[7] for s in c.getVisualShapeData(window.ghost)]})

shown = result.watch((0.5, 1.5), max_frames=int(sys.argv[4]), on_frame=record)
print(json.dumps({"shown": shown, "frames": frames}))
"""


@needs_xvfb
def test_the_window_plays_the_logged_robot_beside_the_twin(display, tmp_path):
    # the real window on the shipped firmware log (plant mode, 7-9 s of the log; the
    # window 0.5-1.5 s of that holds its push at 8.01 s): each frame's two drawn bodies
    # read back at the aligned rows' logged and twin attitudes
    env = {**os.environ, "DISPLAY": display, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", WATCH, str(LOG), str(COLUMNS),
                           str(tmp_path), "6"], capture_output=True, text=True,
                          timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["shown"] == 6 == len(out["frames"])  # it ended by itself
    with (tmp_path / "aligned.csv").open() as fh:
        table = list(csv.DictReader(fh))

    def value(row: int, name: str) -> float:
        return float(table[row][name]) if table[row][name] else 0.0  # no twin: upright

    rows = [f["row"] for f in out["frames"]]
    assert all(0.5 <= float(table[r]["t_s"]) <= 1.5 for r in rows)
    # the row shown is the wall clock's: 6 frames take at least 6 / WINDOW_FPS s, so log
    # time has moved (which rows depends on the machine's speed)
    assert len(set(rows)) >= 2
    for frame in out["frames"]:
        assert frame["bodies"] >= 3  # the floor, the twin and its ghost
        assert {tuple(rgba) for rgba in frame["ghost_rgba"]} == {GHOST_RGBA}
        for body, side in (("ghost", "real"), ("twin", "twin")):
            roll, pitch, _ = kinematics.euler_from_rows(frame[body])
            assert roll == pytest.approx(value(frame["row"], f"{side}.roll"), abs=1e-9)
            assert pitch == pytest.approx(value(frame["row"], f"{side}.pitch"), abs=1e-9)


@needs_xvfb
def test_the_command_watches_until_ctrl_c_then_exits_with_its_verdict(display, tmp_path):
    env = {**os.environ, "DISPLAY": display, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "telemetry", "replay", str(LOG),
                             "--columns", str(COLUMNS), "--mode", "plant", "--start", "7",
                             "--end", "9", "--gui", "--no-progress", "--out", str(tmp_path)],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            env=env, cwd=ROOT)
    try:
        assert proc.stderr is not None
        for line in proc.stderr:
            if line.startswith("replay --gui: watching"):
                break
        else:
            pytest.fail("the command ended before watching")
        assert "watching 0-5 s" in line  # no --ghost: the first DEFAULT_SECONDS
        time.sleep(3.0)
        assert proc.poll() is None  # still watching: it loops until stopped
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0  # Ctrl-C ends the watching; the replay passed
        assert (tmp_path / "report.html").exists()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
