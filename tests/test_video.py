"""Videos of a run: headless frames that follow the logged state, written as GIF and MP4."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin import runlog
from twin.params import Params
from twin.video import (
    VideoError,
    VideoSettings,
    check_video_path,
    frame_rows,
    render_frames,
    travel_and_joint_angles,
    write_video,
)

ROOT = Path(__file__).resolve().parents[1]
SMALL = VideoSettings(fps=10, width=96, height=72)


def still_table(n: int, roll: float = 0.0, wheel_speed: float = 0.0) -> np.ndarray:
    """A run log at 100 Hz holding one state: roll [rad], travel wheel speed [rad/s]."""
    rows = runlog.empty(n)
    rows["t_us"] = np.arange(n) * Params().timing.control_dt_us
    for s in runlog.STATE_NAMES:
        rows[f"true_{s}"] = 0.0
    rows["true_roll"] = roll
    rows["true_wheel_speed"] = wheel_speed
    return rows


def test_frame_rows_sample_the_log_at_the_frame_rate():
    # 1 s of 100 Hz rows at 10 frames/s: frames at 0, 0.1, ..., 0.9 s are rows 0, 10, ... 90
    # (the log's last row is at 0.99 s, so there is no frame at 1.0 s).
    t_us = np.arange(100) * 10_000
    assert frame_rows(t_us, 10).tolist() == list(range(0, 100, 10))


def test_travel_is_the_integrated_ground_speed():
    # Closed form: at a constant wheel speed w the axle travels w R_w t, and the wheel's
    # joint angle (relative to the body, no pitch rate) is w t.
    params = Params()
    rows = still_table(101, wheel_speed=2.0)
    travel, rw, wheel = travel_and_joint_angles(rows, params, "true")
    t_end = 100 * params.timing.control_dt_us * 1e-6
    assert travel[-1] == pytest.approx(2.0 * params.robot.wheel_radius * t_end, rel=1e-12)
    assert wheel[-1] == pytest.approx(2.0 * t_end, rel=1e-12) and rw[-1] == 0.0


def test_frames_show_the_logged_tilt():
    # Same camera, robot upright vs rolled by 20 degrees: the rendered view must differ
    # (TinyRenderer draws the pose it is given); the same pose twice must not.
    upright = render_frames(still_table(20), Params(), SMALL)
    again = render_frames(still_table(20), Params(), SMALL)
    rolled = render_frames(still_table(20, roll=np.radians(20)), Params(), SMALL)
    assert upright[0].shape == (72, 96 + 96, 3) and upright[0].dtype == np.uint8
    view = slice(0, 96)
    assert np.array_equal(upright[0][:, view], again[0][:, view])
    assert np.mean(upright[0][:, view] != rolled[0][:, view]) > 0.01


def test_gif_and_mp4_are_written(tmp_path):
    rows = still_table(50)
    gif = write_video(rows, tmp_path / "run.gif", settings=SMALL)
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 5 and im.size == (192, 72)  # 0.5 s at 10 frames/s
    pytest.importorskip("imageio_ffmpeg")
    mp4 = write_video(rows, tmp_path / "run.mp4", settings=SMALL)
    assert mp4.stat().st_size > 0


def test_bad_video_names_and_logs_are_refused(tmp_path):
    with pytest.raises(VideoError, match=r"\.gif or \.mp4"):
        check_video_path(tmp_path / "run.avi")
    with pytest.raises(VideoError, match="fewer than two rows"):
        write_video(still_table(1), tmp_path / "run.gif")


def test_simulate_video_option(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "twin", "simulate", "--seconds", "0.3",
                           "--no-plot", "--out", str(out), "--video", str(out / "run.gif")],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert (out / "run.gif").stat().st_size > 0
    bad = subprocess.run([sys.executable, "-m", "twin", "simulate", "--seconds", "0.3",
                          "--out", str(out), "--video", str(out / "run.avi")],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
