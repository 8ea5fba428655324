"""PyBullet's window for ``twin simulate --gui``: on the robot, following it, with its
tilt and duties shown and the arrow keys to push it.

PyBullet's window opens with its camera 5 m away (the 0.42 m robot is a few pixels) and
its debug panels (the parameter panel and three "Synthetic Camera" previews) covering a
third of it. :func:`configure_window` hides them and places the camera on the robot,
:func:`camera_pose` (the following camera of ``twin simulate --video``, closer: 2 robot
heights, 0.84 m for Table I's robot); :class:`Viewer` then, after each control step,
moves the camera's target with the robot (the user may still orbit and zoom it with the
mouse: the camera keeps the distance and direction the user leaves it at), writes the
tilt and the duties above the robot, and turns the arrow keys into pushes on the body
through the scenario's impulse path (:meth:`twin.loop.ClosedLoop.add_impulse`).

The configuration is computed by functions that a headless client can run
(``tests/test_gui.py`` checks the camera pose in DIRECT mode, and opens the window under
a virtual display when one is installed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from twin.loop import ClosedLoop
from twin.params import Params
from twin.quiet import c_output_silenced
from twin.scenario import Impulse
from twin.simulation import Simulation
from twin.video import Camera, robot_height

with c_output_silenced():
    import pybullet

GUI_CAMERA = Camera(distance=2.0, yaw_deg=50.0, pitch_deg=-15.0)
"""The window's camera: 2 robot heights from the robot's middle (0.84 m for Table I),
from the side and a little above, as the video's camera."""
PUSH_N = 4.0
"""Force of one key push [N], at the body's centre of mass: half the largest 50 ms push
the LQR controller rejects with the GY-86 sensors (README, ``twin check --max-push``), so
a push is seen and recovered from."""
PUSH_S = 0.05
"""Duration of one key push [s] (the scenarios' pushes' duration)."""
PUSH_KEYS: dict[int, tuple[float, float, float]] = {
    pybullet.B3G_LEFT_ARROW: (0.0, 1.0, 0.0),
    pybullet.B3G_RIGHT_ARROW: (0.0, -1.0, 0.0),
    pybullet.B3G_UP_ARROW: (1.0, 0.0, 0.0),
    pybullet.B3G_DOWN_ARROW: (-1.0, 0.0, 0.0),
}
"""Arrow keys to push directions (world axes): left/right push sideways (roll),
up/down along the travel direction (pitch)."""
POLL_EVERY = 10
"""Control steps between updates of the text and looks at the keys (10 Hz at the 100 Hz
control rate; a key press waits in PyBullet until it is looked at, and a look costs as
much as a physics step in the window)."""
TEXT_HEIGHT = 1.5
"""Height of the text's first line above the floor, in robot heights: clear of the
reaction wheel seen from the camera."""
HIDDEN_PANELS = ("COV_ENABLE_GUI", "COV_ENABLE_RGB_BUFFER_PREVIEW",
                 "COV_ENABLE_DEPTH_BUFFER_PREVIEW", "COV_ENABLE_SEGMENTATION_MARK_PREVIEW")
"""PyBullet's debug panels turned off: the parameter panel and the three previews."""


@dataclass(frozen=True)
class CameraPose:
    """A view of PyBullet's window: distance [m], yaw and pitch [deg], target [m]."""

    distance: float
    yaw_deg: float
    pitch_deg: float
    target: tuple[float, float, float]


def camera_pose(params: Params, axle: Sequence[float],
                camera: Camera = GUI_CAMERA) -> CameraPose:
    """The camera on the robot whose axle is at ``axle`` (world, [m]): aimed at the
    robot's middle above the axle's floor point, ``camera.distance`` robot heights away."""
    height = robot_height(params)
    return CameraPose(camera.distance * height, camera.yaw_deg, camera.pitch_deg,
                      (float(axle[0]), float(axle[1]), height / 2))


def configure_window(sim: Simulation, pose: CameraPose) -> None:
    """Hide the debug panels and put the camera at ``pose`` (harmless in DIRECT mode)."""
    c = sim.client
    for flag in HIDDEN_PANELS:
        c.configureDebugVisualizer(getattr(pybullet, flag), 0)
    c.resetDebugVisualizerCamera(cameraDistance=pose.distance, cameraYaw=pose.yaw_deg,
                                 cameraPitch=pose.pitch_deg,
                                 cameraTargetPosition=list(pose.target))


def pushes_for_keys(events: Mapping[int, int], t: float) -> list[Impulse]:
    """The pushes the arrow keys pressed since the last look ask for, starting at ``t``
    [s] (``events``: PyBullet's ``getKeyboardEvents()``, key code to state bits)."""
    return [Impulse(kind="force", t=t, duration=PUSH_S, magnitude=PUSH_N,
                    direction=direction)
            for key, direction in PUSH_KEYS.items()
            if events.get(key, 0) & pybullet.KEY_WAS_TRIGGERED]


def status_text(row: np.void) -> str:
    """The tilt [deg] and the duties of a run-log row, one line."""
    roll, pitch = np.rad2deg(row["true_roll"]), np.rad2deg(row["true_pitch"])
    return (f"roll {roll:+5.1f} deg  pitch {pitch:+5.1f} deg   "
            f"duty rw {row['duty_rw']:+.2f}  wheel {row['duty_wheel']:+.2f}")


class Viewer:
    """Keeps PyBullet's window on the robot of ``loop`` (module docstring)."""

    def __init__(self, loop: ClosedLoop) -> None:
        self.loop = loop
        self.sim = loop.sim
        self._height = robot_height(loop.params)
        self._text_ids: list[int] = []
        pose = camera_pose(loop.params, self._axle())
        self._view = (pose.distance, pose.yaw_deg, pose.pitch_deg)
        """Distance [m], yaw and pitch [deg] the camera keeps while it follows: ours
        until the mouse moves in the window, then the window's (its read-back lags
        behind a reset, so it is not read otherwise)."""
        configure_window(self.sim, pose)

    def _axle(self) -> tuple[float, float, float]:
        return self.sim.client.getBasePositionAndOrientation(self.sim.robot)[0]

    def update(self, row: np.void) -> None:
        """After a control step (``row``, its log row): follow, write, take the keys."""
        c = self.sim.client
        if c.getMouseEvents():  # the user may have orbited or zoomed: keep their view
            view = c.getDebugVisualizerCamera()
            self._view = (view[10], view[8], view[9])
        axle = self._axle()
        distance, yaw, pitch = self._view
        c.resetDebugVisualizerCamera(cameraDistance=distance, cameraYaw=yaw,
                                     cameraPitch=pitch,
                                     cameraTargetPosition=[axle[0], axle[1],
                                                           self._height / 2])
        if self.loop.k % POLL_EVERY == 1 or not self._text_ids:
            t = self.loop.k * self.loop.params.timing.control_dt
            for push in pushes_for_keys(c.getKeyboardEvents(), t):
                self.loop.add_impulse(push)
            self._write([status_text(row), "arrow keys: push"], axle)

    def _write(self, lines: list[str], axle: Sequence[float]) -> None:
        c = self.sim.client
        ids = []
        for i, line in enumerate(lines):
            position = [axle[0], axle[1], self._height * (TEXT_HEIGHT - 0.1 * i)]
            replace = self._text_ids[i] if i < len(self._text_ids) else -1
            ids.append(c.addUserDebugText(line, position, textColorRGB=[0.1, 0.1, 0.1],
                                          textSize=1.2, replaceItemUniqueId=replace))
        self._text_ids = ids
