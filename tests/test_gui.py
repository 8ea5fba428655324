"""``twin simulate --gui``: the camera on the robot, the panels off, the arrow keys' pushes.

What needs no window runs in DIRECT mode; the window itself opens under a virtual X
display (Xvfb) when one is installed, and that test is skipped otherwise.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin import runlog
from twin.gui import PUSH_KEYS, PUSH_N, PUSH_S, camera_pose, configure_window, pushes_for_keys
from twin.loop import ClosedLoop, paper_scenario
from twin.params import Params
from twin.scenario import Impulse
from twin.simulation import Simulation, pybullet
from twin.video import robot_height

ROOT = Path(__file__).resolve().parents[1]


def test_the_camera_opens_on_the_robot_under_a_metre_away():
    # issue: the window opened 5 m away; the camera must be 0.6-1 m from the robot,
    # aimed at its middle, for Table I's robot and for a robot twice as tall (the
    # distance scales with the robot's height)
    for scale in (1.0, 2.0):
        params = Params()
        rb = params.robot
        params = params.replace({
            "robot.wheel_radius": rb.wheel_radius * scale,
            "robot.rw_offset": rb.rw_offset * scale,
            "robot.reaction_wheel_radius": rb.reaction_wheel_radius * scale})
        with Simulation(params) as sim:
            sim.reset(paper_scenario().initial_state())
            axle = sim.client.getBasePositionAndOrientation(sim.robot)[0]
            pose = camera_pose(params, axle)
            configure_window(sim, pose)  # DIRECT: nothing to configure, and no error
        height = robot_height(params)
        assert pose.distance == pytest.approx(2.0 * height)
        assert (0.6 * scale <= pose.distance <= 1.0 * scale)
        assert pose.target == pytest.approx((axle[0], axle[1], height / 2))
        assert -90.0 < pose.pitch_deg < 0.0  # from above the floor


def test_only_a_newly_pressed_arrow_key_pushes():
    left = pybullet.B3G_LEFT_ARROW
    pushes = pushes_for_keys({left: pybullet.KEY_WAS_TRIGGERED | pybullet.KEY_IS_DOWN}, 1.5)
    assert pushes == [Impulse(kind="force", t=1.5, duration=PUSH_S, magnitude=PUSH_N,
                              direction=PUSH_KEYS[left])]
    assert pushes_for_keys({left: pybullet.KEY_IS_DOWN}, 1.5) == []  # held, not new
    assert pushes_for_keys({ord("a"): pybullet.KEY_WAS_TRIGGERED}, 1.5) == []


def test_a_push_added_during_the_run_is_the_scenarios_push():
    # A key's push goes through ClosedLoop.add_impulse into the scenario's impulse path:
    # adding it at step 50 must give the bytes of a run whose scenario had it from the
    # start (same seed), and a run that differs from the unpushed one.
    dt = Params().timing.control_dt
    push = pushes_for_keys({pybullet.B3G_LEFT_ARROW: pybullet.KEY_WAS_TRIGGERED}, 50 * dt)[0]
    base = paper_scenario()
    planned = dataclasses.replace(base, impulses=(push,))

    def run(scenario, add_at=None):
        with ClosedLoop(scenario=scenario, seed=3) as loop:
            rows = []
            for k in range(150):
                if k == add_at:
                    loop.add_impulse(push)
                rows.append(loop.step())
        return np.array(rows, dtype=runlog.DTYPE)

    live, scripted, unpushed = run(base, add_at=50), run(planned), run(base)
    assert live.tobytes() == scripted.tobytes()
    assert live[:50].tobytes() == unpushed[:50].tobytes()  # nothing before the push
    # the 4 N, 50 ms sideways push tilts the robot visibly: 1.7 deg more roll at most
    # within the next second on this seed (measured); a push that did not act gives 0
    deviation = np.rad2deg(np.abs(live["true_roll"] - unpushed["true_roll"])).max()
    assert deviation > 1.0


@pytest.mark.skipif(shutil.which("Xvfb") is None, reason="no Xvfb (virtual X display)")
def test_the_window_opens_and_runs_under_a_virtual_display(tmp_path, display):
    # the whole --gui path (window, panels off, camera, text, keyboard and mouse polls)
    # on a real X server (tests/conftest.py); exit 0 is a run that balanced to the end
    env = {**os.environ, "DISPLAY": display, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-m", "twin", "simulate", "--gui",
                          "--seconds", "0.5", "--out", str(tmp_path), "--json"],
                         capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "run.csv").exists()
