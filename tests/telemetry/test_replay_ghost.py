"""The replay report's ghost: a chosen window animated, the logged robot's attitude as a
pale ghost beside the twin."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from telemetry.replay import from_table, replay, write_report
from telemetry.replay.report import GHOST_FPS, GHOST_SIZE
from twin import runlog
from twin.loop import simulate
from twin.params import Params
from twin.video import VideoSettings, ghost_frames

SMALL = VideoSettings(fps=10, width=64, height=48)


@pytest.fixture(scope="module")
def estimator_replay():
    return replay(from_table(simulate(seconds=1.0).rows), "estimator", Params())


def test_the_report_animates_the_chosen_window(estimator_replay, tmp_path):
    written = write_report(estimator_replay, tmp_path, ghost=(0.2, 0.6))
    gif = tmp_path / "ghost.gif"
    assert gif in written
    t = estimator_replay.table["t_s"]
    inside = t[(t >= 0.2) & (t <= 0.6)]
    with Image.open(gif) as image:
        # one frame per 1/GHOST_FPS s of log time from the window's first row to its last
        # (0.21-0.60 s here: the row at 0.2 s is a hair earlier in floating point)
        assert image.n_frames == int((inside[-1] - inside[0]) * GHOST_FPS + 1e-9) + 1
        assert image.size == (2 * GHOST_SIZE[0], GHOST_SIZE[1])  # log and twin side by side
    assert "data:image/gif;base64," in (tmp_path / "report.html").read_text()


@pytest.mark.parametrize(("window", "message"), [((0.6, 0.2), "START < END"),
                                                 ((5.0, 6.0), "fewer than two rows")])
def test_a_window_without_rows_fails_before_anything_is_written(estimator_replay, tmp_path,
                                                                window, message):
    out = tmp_path / "report"
    with pytest.raises(ValueError, match=message):
        write_report(estimator_replay, out, ghost=window)
    assert not out.exists()


def _held(roll_deg: float, n: int = 3) -> np.ndarray:
    rows = runlog.empty(n)
    rows["t_us"] = np.arange(n) * Params().timing.control_dt_us
    for s in runlog.STATE_NAMES:
        rows[f"true_{s}"] = 0.0
    rows["true_roll"] = np.deg2rad(roll_deg)
    return rows


def _reddish(panel: np.ndarray) -> int:
    """Pixels of the reaction wheel's red (the URDF's colour; the ghost has none)."""
    r, g, b = (panel[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((r > 120) & (r > g + 60) & (r > b + 60)))


def test_the_ghost_is_pale_and_drawn_at_its_own_attitude():
    upright = ghost_frames(_held(0.0), _held(0.0), Params(), SMALL)[0]
    tilted = ghost_frames(_held(15.0), _held(0.0), Params(), SMALL)[0]
    w = SMALL.width
    assert upright.shape == (SMALL.height, 2 * w, 3)
    ghost, robot = upright[:, :w], upright[:, w:]
    assert _reddish(ghost) == 0 and _reddish(robot) > 20
    # the ghost follows its own table: tilting it changes its panel, not the twin's
    assert tilted[:, :w].tobytes() != ghost.tobytes()
    assert tilted[:, w:].tobytes() == robot.tobytes()
