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

:func:`play_ghost` (``telemetry replay --gui``) shows two run logs of the same rows in
the window instead: a robot and, beside it, a pale ghost of the other (the bodies of
:func:`twin.video.ghost_frames`, posed by the same :meth:`twin.video.Scene.place`), played
in real time and looped, the camera on the pair, until ``q``, Ctrl-C or the window's close.

The configuration is computed by functions that a headless client can run
(``tests/test_gui.py`` checks the camera pose in DIRECT mode, and opens the window under
a virtual display when one is installed).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.loop import ClosedLoop
from twin.params import Params
from twin.quiet import c_output_silenced
from twin.scenario import Impulse
from twin.simulation import Simulation
from twin.urdf import BODY_LINK
from twin.video import GHOST_RGBA, Camera, Poses, Scene, VideoError, VideoSettings, robot_height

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
GHOST_CAMERA = Camera(distance=2.3, yaw_deg=GUI_CAMERA.yaw_deg,
                      pitch_deg=GUI_CAMERA.pitch_deg)
"""The camera of :func:`play_ghost`: as :data:`GUI_CAMERA`, a little further (0.97 m
for Table I) to hold the two robots and the caption above them."""
GHOST_SIDE = 1.25
"""The ghost's place beside the robot in :func:`play_ghost`, in robot heights along -y
(0.53 m for Table I: the reaction wheels, 0.4 m across in the y-z plane, stand 0.13 m
apart upright)."""
WINDOW_FPS = 25
"""Frames per second :func:`play_ghost` aims at (the video's rate); the row shown is
the one of the wall clock's time, so a slower window skips rows, not time."""
LOOP_HOLD_S = 1.0
"""Seconds :func:`play_ghost` holds the last row before it plays the rows again."""
CAPTION_EVERY_S = 0.2
"""Seconds of wall time between rewrites of :func:`play_ghost`'s caption (a rewrite
takes the window's frames: :class:`DebugText`)."""
QUIT_KEY = ord("q")
"""The key that ends :func:`play_ghost`."""
LABEL_HEIGHT = 1.05
"""Height of each robot's label above the floor, in robot heights: just above its
reaction wheel, below the caption."""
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


def tilt_text(label: str, roll: float, pitch: float) -> str:
    """``label``'s roll and pitch (given in [rad]) in degrees, one line ("no state" when
    either is not finite)."""
    if not (math.isfinite(roll) and math.isfinite(pitch)):
        return f"{label}: no state"
    return f"{label}: roll {math.degrees(roll):+5.1f} deg  pitch {math.degrees(pitch):+5.1f} deg"


class FollowCamera:
    """The window's camera on a moving target, at the distance and from the direction
    the user leaves it at (orbit and zoom with the mouse), starting at ``pose``."""

    def __init__(self, sim: Simulation, pose: CameraPose) -> None:
        self._client = sim.client
        self._view = (pose.distance, pose.yaw_deg, pose.pitch_deg)
        """Distance [m], yaw and pitch [deg] the camera keeps while it follows: ours
        until the mouse moves in the window, then the window's (its read-back lags
        behind a reset, so it is not read otherwise)."""

    def follow(self, target: Sequence[float]) -> None:
        """Aim at ``target`` [m, world]."""
        c = self._client
        if c.getMouseEvents():  # the user may have orbited or zoomed: keep their view
            view = c.getDebugVisualizerCamera()
            self._view = (view[10], view[8], view[9])
        distance, yaw, pitch = self._view
        c.resetDebugVisualizerCamera(cameraDistance=distance, cameraYaw=yaw,
                                     cameraPitch=pitch, cameraTargetPosition=list(target))


class DebugText:
    """Lines of text in the window, each at a position [m], replaced in place: in world
    axes, or in the frame of link ``parent`` = (body id, link index), whose moves the
    text then follows by itself.

    PyBullet's window takes one of its frames to add or replace a text (a few ms on a
    graphics card, 0.2 s under a software-rendered virtual display): a line that did not
    change is not written again.
    """

    def __init__(self, sim: Simulation, parent: tuple[int, int] | None = None) -> None:
        self._client = sim.client
        self._parent = {} if parent is None else {"parentObjectUniqueId": parent[0],
                                                  "parentLinkIndex": parent[1]}
        self._ids: list[int] = []
        self._shown: list[tuple[str, tuple[float, ...]]] = []

    @property
    def written(self) -> bool:
        return bool(self._ids)

    def write(self, lines: Sequence[tuple[str, Sequence[float]]]) -> None:
        """Show ``lines`` (text, position) instead of the last ones."""
        for i, (line, position) in enumerate(lines):
            item = (line, tuple(float(v) for v in position))
            if i < len(self._shown) and self._shown[i] == item:
                continue
            replace = self._ids[i] if i < len(self._ids) else -1
            uid = self._client.addUserDebugText(
                line, list(item[1]), textColorRGB=[0.1, 0.1, 0.1], textSize=1.2,
                replaceItemUniqueId=replace, **self._parent)
            if i < len(self._ids):
                self._ids[i], self._shown[i] = uid, item
            else:
                self._ids.append(uid)
                self._shown.append(item)


def stacked(lines: Sequence[str], x: float, y: float,
            height: float) -> list[tuple[str, tuple[float, float, float]]]:
    """``lines`` one above the next over the floor point (x, y) [m], the first at
    :data:`TEXT_HEIGHT` robot heights (``height`` [m]), 0.1 robot height apart."""
    return [(line, (x, y, height * (TEXT_HEIGHT - 0.1 * i))) for i, line in enumerate(lines)]


class Viewer:
    """Keeps PyBullet's window on the robot of ``loop`` (module docstring)."""

    def __init__(self, loop: ClosedLoop) -> None:
        self.loop = loop
        self.sim = loop.sim
        self._height = robot_height(loop.params)
        self._text = DebugText(self.sim)
        pose = camera_pose(loop.params, self._axle())
        self._camera = FollowCamera(self.sim, pose)
        configure_window(self.sim, pose)

    def _axle(self) -> tuple[float, float, float]:
        return self.sim.client.getBasePositionAndOrientation(self.sim.robot)[0]

    def update(self, row: np.void) -> None:
        """After a control step (``row``, its log row): follow, write, take the keys."""
        axle = self._axle()
        self._camera.follow((axle[0], axle[1], self._height / 2))
        if self.loop.k % POLL_EVERY == 1 or not self._text.written:
            t = self.loop.k * self.loop.params.timing.control_dt
            for push in pushes_for_keys(self.sim.client.getKeyboardEvents(), t):
                self.loop.add_impulse(push)
            self._text.write(stacked([status_text(row), "arrow keys: push"], axle[0],
                                     axle[1], self._height))


class GhostWindow:
    """PyBullet's window (a DIRECT client with ``gui=False``) with a robot in its own
    colours and its ghost (:data:`twin.video.GHOST_RGBA`) :data:`GHOST_SIDE` robot
    heights beside it, posed row by row (:meth:`show`), the camera on the pair.

    Each robot's label rides on its body; the caption (:meth:`write`) rides on the
    robot's body, above the middle of the pair.

    Attributes
    ----------
    sim
        The world (:class:`twin.simulation.Simulation`): ``sim.client``, ``sim.links``.
    robot, ghost
        The two robots' body ids.

    Raises
    ------
    twin.simulation.DisplayError
        ``gui`` and no display to open the window on.
    """

    def __init__(self, params: Params, labels: tuple[str, str] = ("log", "twin"), *,
                 gui: bool = True) -> None:
        self.scene = Scene(params, VideoSettings(), gui=gui)
        self.sim = self.scene.sim
        c = self.sim.client
        c.configureDebugVisualizer(pybullet.COV_ENABLE_RENDERING, 0)  # set up undrawn
        self.robot = self.sim.robot
        self.ghost = self.scene.add_robot(GHOST_RGBA)
        self.labels = labels
        self._height = robot_height(params)
        self._side = -GHOST_SIDE * self._height
        pose = camera_pose(params, (0.0, self._side / 2, 0.0), GHOST_CAMERA)
        configure_window(self.sim, pose)
        self._camera = FollowCamera(self.sim, pose)
        body = self.sim.links[BODY_LINK]
        above_axle = LABEL_HEIGHT * self._height - params.robot.wheel_radius
        for label, robot in zip(labels, (self.ghost, self.robot), strict=True):
            DebugText(self.sim, (robot, body)).write([(label, (0.0, 0.0, above_axle))])
        self._caption = DebugText(self.sim, (self.robot, body))
        self._caption_at = (self._side / 2, -params.robot.wheel_radius)
        """The caption in the robot's body frame (origin on the axle): its y [m] (the
        middle of the pair) and the floor's height [m] (a wheel radius below)."""
        c.configureDebugVisualizer(pybullet.COV_ENABLE_RENDERING, 1)

    def show(self, ghost: Poses, robot: Poses, row: int) -> None:
        """Pose the ghost at ``ghost``'s ``row`` and the robot at ``robot``'s, and aim
        the camera between them."""
        at_ghost = self.scene.place(ghost, row, body=self.ghost, side=self._side)
        at_robot = self.scene.place(robot, row)
        self._camera.follow(((at_ghost[0] + at_robot[0]) / 2,
                             (at_ghost[1] + at_robot[1]) / 2, self._height / 2))

    def write(self, caption: Sequence[str]) -> None:
        """Write ``caption``'s lines above the pair (the lines that changed)."""
        y, floor = self._caption_at
        self._caption.write([(line, (0.0, y, z + floor))
                             for line, (_x, _y, z) in stacked(caption, 0.0, 0.0,
                                                              self._height)])

    def quit_asked(self) -> bool:
        """Whether :data:`QUIT_KEY` was pressed since the last look."""
        events = self.sim.client.getKeyboardEvents()
        return bool(events.get(QUIT_KEY, 0) & pybullet.KEY_WAS_TRIGGERED)

    def close(self) -> None:
        self.scene.close()


def ghost_caption(ghost: np.ndarray, robot: np.ndarray,
                  labels: tuple[str, str]) -> Callable[[int], list[str]]:
    """The default caption of :func:`play_ghost`: the row's time since the first row and
    each table's true roll and pitch."""
    t0 = robot["t_us"][0]

    def caption(row: int) -> list[str]:
        return [f"t {(robot['t_us'][row] - t0) * 1e-6:.2f} s"] + [
            tilt_text(label, float(table["true_roll"][row]), float(table["true_pitch"][row]))
            for label, table in zip(labels, (ghost, robot), strict=True)] + ["q: quit"]

    return caption


def play_ghost(ghost: np.ndarray, robot: np.ndarray, params: Params, *,
               labels: tuple[str, str] = ("log", "twin"),
               caption: Callable[[int], Sequence[str]] | None = None,
               max_frames: int | None = None,
               on_frame: Callable[[int, GhostWindow], Any] | None = None) -> int:
    """Play two run logs of the same rows in PyBullet's window (:class:`GhostWindow`):
    ``ghost``'s robot pale beside ``robot``'s, each at its true state (else its
    estimate), in real time, looped (the last row held :data:`LOOP_HOLD_S`), until
    :data:`QUIT_KEY`, Ctrl-C, the window's close or ``max_frames`` frames; the number of
    frames shown.

    ``caption(row)``: the lines written above the pair (default :func:`ghost_caption`);
    ``on_frame(row, window)`` is called after each frame is posed.

    Raises
    ------
    twin.simulation.DisplayError
        No display to open the window on.
    twin.video.VideoError
        Fewer than two rows, tables of different lengths, or a table without a state.
    """
    if len(robot) < 2 or len(ghost) != len(robot):
        raise VideoError("a ghost needs two run logs of the same rows (two or more)")
    poses = (Poses.of(ghost, params), Poses.of(robot, params))
    caption = caption or ghost_caption(ghost, robot, labels)
    t = (robot["t_us"] - robot["t_us"][0]) * 1e-6
    period = float(t[-1]) + LOOP_HOLD_S
    shown = 0
    written = -math.inf
    window: GhostWindow | None = None
    with c_output_silenced():  # the window's C chatter ("ven = ...", its threads' ends)
        try:
            window = GhostWindow(params, labels)
            start = time.monotonic()
            while max_frames is None or shown < max_frames:
                frame_start = time.monotonic()
                now = frame_start - start
                row = int(np.searchsorted(t, now % period + 1e-9, side="right")) - 1
                window.show(*poses, row)
                if now - written >= CAPTION_EVERY_S:
                    window.write(caption(row))
                    written = now
                shown += 1
                if on_frame is not None:
                    on_frame(row, window)
                if window.quit_asked():
                    break
                time.sleep(max(0.0, 1.0 / WINDOW_FPS - (time.monotonic() - frame_start)))
        except KeyboardInterrupt:  # ends the watching, also while the window opens
            pass
        except pybullet.error:
            if window is None or window.sim.client.isConnected():
                raise
            # the user closed the window: PyBullet's calls fail from then on
        finally:
            if window is not None:
                window.close()
    return shown
