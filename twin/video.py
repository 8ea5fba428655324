"""Watch a run without a display: a video of the robot beside its tilt traces.

The video is made *after* the run, from its run log, so rendering never touches the
simulation's path (a run without ``--video`` costs what it always did). Each frame places
the robot of the run's parameters in a PyBullet DIRECT client of its own at the logged
true state (:meth:`twin.simulation.Simulation.reset`), renders it with PyBullet's
TinyRenderer (software, headless) from a camera that follows the axle, and puts the roll
and pitch traces beside it with a cursor at the frame's time.

What the log does not hold is integrated from what it does: the travel along x from the
travel wheel's ground speed (``x = ∫ θ̇w R_w dt``; the heading is not logged, so the
robot travels along x), and the two wheels' joint angles from their speeds, so the wheels
are seen to turn. A checkerboard floor (visual only) makes the travel visible.

``.gif`` is written with Pillow (a matplotlib dependency); ``.mp4`` needs the ``video``
extra (``imageio`` with ``imageio-ffmpeg``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin.params import Params
from twin.runlog import states

FORMATS = (".gif", ".mp4")


class VideoError(ValueError):
    """A video that cannot be made (unknown format, missing package, empty run)."""


@dataclass(frozen=True)
class Camera:
    """Where the camera looks from, following the robot's axle.

    Attributes
    ----------
    distance
        Camera to the robot's middle, in robot heights (wheel radius + reaction wheel
        offset + reaction wheel radius, from the parameters: 0.42 m for Table I's robot).
    yaw_deg, pitch_deg
        Direction the camera looks from (PyBullet's yaw/pitch of the view) [deg].
    fov_deg
        Vertical field of view [deg].
    """

    distance: float = 2.6
    yaw_deg: float = 50.0
    pitch_deg: float = -15.0
    fov_deg: float = 50.0


@dataclass(frozen=True)
class VideoSettings:
    """Frame rate and size of a video.

    Attributes
    ----------
    fps
        Frames per second of run time (the run log has 100 rows per second).
    width, height
        Size of the robot's view [px]; the traces panel beside it has the same height.
    """

    fps: int = 25
    width: int = 320
    height: int = 240
    camera: Camera = Camera()


def robot_height(params: Params) -> float:
    """The robot's height [m], floor to the reaction wheel's top: wheel radius +
    reaction wheel offset + reaction wheel radius (0.42 m for Table I): the unit of
    :attr:`Camera.distance`."""
    rb = params.robot
    return rb.wheel_radius + rb.rw_offset + rb.reaction_wheel_radius


def frame_rows(t_us: np.ndarray, fps: int) -> np.ndarray:
    """Index of the run-log row shown in each frame: the last row at or before the
    frame's time ``k / fps`` since the first row."""
    t = (t_us - t_us[0]) * 1e-6
    frame_t = np.arange(0.0, t[-1] + 1e-9, 1.0 / fps)
    return np.searchsorted(t, frame_t + 1e-9, side="right") - 1


def travel_and_joint_angles(table: np.ndarray, params: Params,
                            state_prefix: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Travel along x [m], reaction wheel and travel wheel joint angles [rad] per row,
    integrated from the logged speeds with the control period (rectangle rule)."""
    dt = params.timing.control_dt_us * 1e-6
    wheel = np.nan_to_num(table[f"{state_prefix}_wheel_speed"])
    rw = np.nan_to_num(table[f"{state_prefix}_rw_speed"])
    pitch_rate = np.nan_to_num(table[f"{state_prefix}_pitch_rate"])
    travel = np.concatenate([[0.0], np.cumsum(wheel[:-1]) * dt * params.robot.wheel_radius])
    rw_angle = np.concatenate([[0.0], np.cumsum(rw[:-1]) * dt])
    wheel_angle = np.concatenate([[0.0], np.cumsum((wheel - pitch_rate)[:-1]) * dt])
    return travel, rw_angle, wheel_angle


def _state_prefix(table: np.ndarray) -> str:
    for prefix in ("true", "est"):
        if np.isfinite(states(table, prefix)).all(axis=1).any():
            return prefix
    raise VideoError("the run log has neither a true state nor an estimate to show")


@dataclass(frozen=True)
class Poses:
    """Where a run log puts its robot, row by row: the state it is drawn at (its true
    state, else its estimate; 0 where not finite), its travel along x [m] and its two
    joint angles [rad] (:func:`travel_and_joint_angles`)."""

    state: np.ndarray
    travel: np.ndarray
    rw_angle: np.ndarray
    wheel_angle: np.ndarray

    @classmethod
    def of(cls, table: np.ndarray, params: Params) -> Poses:
        """The poses of run log ``table``.

        Raises
        ------
        VideoError
            The run log has neither a true state nor an estimate.
        """
        prefix = _state_prefix(table)
        return cls(np.nan_to_num(states(table, prefix)),
                   *travel_and_joint_angles(table, params, prefix))


class Scene:
    """The robot and a checkerboard floor in a client of its own, posed frame by frame
    (``colour``: RGBA [0-1] of every link instead of the URDF's colours; ``gui``: in
    PyBullet's window instead of a headless DIRECT client)."""

    def __init__(self, params: Params, settings: VideoSettings,
                 colour: tuple[float, float, float, float] | None = None, *,
                 gui: bool = False) -> None:

        from twin.simulation import Simulation

        self.sim = Simulation(params, gui=gui)
        self.settings = settings
        c = self.sim.client
        if colour is not None:  # every link of the robot in one colour (a ghost)
            _paint(c, self.sim.robot, colour)
        if not gui:  # PyBullet's window draws the floor plane itself, checkered
            _checkerboard(c)
        self._height = robot_height(params)
        """The robot's height [m]: the camera's scale."""
        self._projection = c.computeProjectionMatrixFOV(
            fov=settings.camera.fov_deg, aspect=settings.width / settings.height,
            nearVal=0.02, farVal=10.0)

    def add_robot(self, colour: tuple[float, float, float, float] | None = None) -> int:
        """A second robot in this scene (its body id, posed by :meth:`place`), every link
        in ``colour`` if given (:meth:`twin.simulation.Simulation.add_robot`)."""
        body = self.sim.add_robot()
        if colour is not None:
            _paint(self.sim.client, body, colour)
        return body

    def place(self, poses: Poses, row: int, *, body: int | None = None,
              side: float = 0.0) -> tuple[float, float, float]:
        """Pose the robot (or ``body``, from :meth:`add_robot`) at ``poses``' ``row``:
        its state, moved by its travel along x and by ``side`` [m] along y; returns its
        axle's position [m]."""
        c = self.sim.client
        robot = self.sim.robot if body is None else body
        self.sim.reset(poses.state[row], body=body,
                       joint_angles=(float(poses.rw_angle[row]),
                                     float(poses.wheel_angle[row])))
        pos, orn = c.getBasePositionAndOrientation(robot)
        moved = (pos[0] + float(poses.travel[row]), pos[1] + side, pos[2])
        c.resetBasePositionAndOrientation(robot, list(moved), orn)
        return moved

    def render(self, state: np.ndarray, travel: float,
               joint_angles: tuple[float, float]) -> np.ndarray:
        """The robot at ``state``, moved ``travel`` [m] along x, with its two joints at
        ``joint_angles`` [rad], from the following camera (uint8, height × width × 3)."""
        pose = Poses(np.asarray(state, dtype=float)[None], np.array([travel]),
                     np.array([joint_angles[0]]), np.array([joint_angles[1]]))
        return self.render_pose(pose, 0)

    def render_pose(self, poses: Poses, row: int) -> np.ndarray:
        """:meth:`render` of ``poses``' ``row`` (:meth:`place`)."""
        import pybullet

        c, cam = self.sim.client, self.settings.camera
        moved = self.place(poses, row)
        view = c.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[moved[0], moved[1], self._height / 2],
            distance=cam.distance * self._height,
            yaw=cam.yaw_deg, pitch=cam.pitch_deg, roll=0.0, upAxisIndex=2)
        _w, _h, rgba, _depth, _seg = c.getCameraImage(
            self.settings.width, self.settings.height, view, self._projection,
            renderer=pybullet.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(
            self.settings.height, self.settings.width, 4)[:, :, :3]

    def close(self) -> None:
        self.sim.close()


def _checkerboard(client: Any) -> None:
    """A checkerboard on the floor, visual only (TinyRenderer draws no collision shape)."""
    import pybullet

    tile = 0.25  # m: the floor's squares, about the robot's height
    n = 24
    for parity, rgba in ((0, [0.85, 0.85, 0.85, 1.0]), (1, [0.35, 0.4, 0.45, 1.0])):
        shape = client.createVisualShape(pybullet.GEOM_BOX,
                                         halfExtents=[tile / 2, tile / 2, 1e-4],
                                         rgbaColor=rgba)
        centres = [[(i - n / 2 + 0.5) * tile, (j - n / 2 + 0.5) * tile, -2e-4]
                   for i in range(n) for j in range(n) if (i + j) % 2 == parity]
        client.createMultiBody(baseMass=0.0, baseVisualShapeIndex=shape,
                               batchPositions=centres)


def _paint(client: Any, body: int, colour: tuple[float, float, float, float]) -> None:
    """Every link of ``body`` (of PyBullet ``client``) in one RGBA colour [0-1]."""
    for link in range(-1, client.getNumJoints(body)):
        client.changeVisualShape(body, link, rgbaColor=list(colour))


class _Traces:
    """The roll and pitch traces drawn once; each frame copies them and adds a cursor."""

    def __init__(self, table: np.ndarray, params: Params, height: int) -> None:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        t = (table["t_us"] - table["t_us"][0]) * 1e-6
        dpi = 100
        fig = Figure(figsize=(height * 4 / 3 / dpi, height / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.17, 0.16, 0.78, 0.76))
        for name, colour in (("roll", "tab:blue"), ("pitch", "tab:orange")):
            for prefix, style in (("true", "-"), ("est", "--")):
                y = np.degrees(table[f"{prefix}_{name}"])
                if np.isfinite(y).any():
                    ax.plot(t, y, style, color=colour, lw=1.0,
                            label=f"{name} ({'true' if prefix == 'true' else 'estimate'})")
        fall = params.run.fall_angle_deg
        ax.set_xlim(t[0], max(t[-1], 1e-3))
        ax.set_ylim(*_tilt_limits(table, fall))
        ax.set_xlabel("t [s]", fontsize=7)
        ax.set_ylabel("tilt [deg]", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=5, loc="upper right")
        canvas.draw()
        self.image = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
        self._ax, self._fig = ax, fig
        x0 = ax.transData.transform((t[0], 0.0))[0]
        x1 = ax.transData.transform((max(t[-1], 1e-3), 0.0))[0]
        self._x_of_t: Callable[[float], int] = (
            lambda s: round(x0 + (x1 - x0) * (s - t[0]) / max(t[-1] - t[0], 1e-3)))
        y_lo, y_hi = ax.transAxes.transform((0.0, 0.0))[1], ax.transAxes.transform((0, 1))[1]
        h = self.image.shape[0]
        self._rows = slice(int(h - y_hi), int(h - y_lo))

    def frame(self, t_s: float) -> np.ndarray:
        img = self.image.copy()
        x = min(max(self._x_of_t(t_s), 0), img.shape[1] - 1)
        img[self._rows, x] = (200, 30, 30)
        return img


def _tilt_limits(table: np.ndarray, fall_deg: float) -> tuple[float, float]:
    angles = np.degrees(np.concatenate([table[f"{p}_{n}"] for p in ("true", "est")
                                        for n in ("roll", "pitch")]))
    peak = float(np.nanmax(np.abs(angles))) if np.isfinite(angles).any() else 1.0
    peak = min(max(peak * 1.15, 1.0), fall_deg)
    return -peak, peak


def render_frames(table: np.ndarray, params: Params,
                  settings: VideoSettings | None = None) -> list[np.ndarray]:
    """The video's frames (uint8, height × (width + panel) × 3) for a run log.

    Raises
    ------
    VideoError
        An empty run log, or one with neither a true state nor an estimate.
    """
    settings = settings or VideoSettings()
    if len(table) < 2:
        raise VideoError("the run log has fewer than two rows")
    poses = Poses.of(table, params)
    traces = _Traces(table, params, settings.height)
    scene = Scene(params, settings)
    frames = []
    t0 = table["t_us"][0]
    try:
        for i in frame_rows(table["t_us"], settings.fps):
            view = scene.render_pose(poses, i)
            panel = traces.frame((table["t_us"][i] - t0) * 1e-6)
            frames.append(np.concatenate([view, panel[: settings.height]], axis=1))
    finally:
        scene.close()
    return frames


def check_video_path(path: str | Path) -> Path:
    """``path`` if a video can be written there (a known suffix, the writer installed).

    Raises
    ------
    VideoError
        Unknown file type, or the ``.mp4`` writer not installed.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise VideoError(f"{path}: expected a .gif or .mp4 file name")
    if suffix == ".mp4":
        _mp4_writer()
    return path


def write_video(table: np.ndarray, path: str | Path, params: Params | None = None,
                settings: VideoSettings | None = None) -> Path:
    """Render a run log to ``path`` (``.gif`` or ``.mp4``); returns the path.

    Raises
    ------
    VideoError
        Unknown file type, the ``.mp4`` writer not installed, or an unusable run log.
    """
    path = check_video_path(path)
    settings = settings or VideoSettings()
    return save_frames(render_frames(table, params or Params(), settings), path, settings.fps)


GHOST_RGBA = (0.78, 0.84, 0.95, 1.0)
"""The ghost's colour: every link pale blue-grey."""


def ghost_frames(ghost: np.ndarray, robot: np.ndarray, params: Params,
                 settings: VideoSettings | None = None,
                 labels: tuple[str, str] = ("log", "twin")) -> list[np.ndarray]:
    """Frames (uint8, height × 2 width × 3) of two run logs of the same rows side by
    side: ``ghost``'s robot pale (:data:`GHOST_RGBA`) on the left, ``robot``'s in its
    own colours on the right, each from the following camera, each labelled.

    Each table's pose is its true state, else its estimate (as :func:`render_frames`).

    Raises
    ------
    VideoError
        Fewer than two rows, tables of different lengths, or a table without a state.
    """
    from PIL import Image, ImageDraw

    settings = settings or VideoSettings()
    if len(robot) < 2 or len(ghost) != len(robot):
        raise VideoError("a ghost needs two run logs of the same rows (two or more)")
    poses = [Poses.of(table, params) for table in (ghost, robot)]
    scenes = [Scene(params, settings, GHOST_RGBA), Scene(params, settings)]
    frames = []
    try:
        for i in frame_rows(robot["t_us"], settings.fps):
            views = []
            for scene, label, pose in zip(scenes, labels, poses, strict=True):
                image = Image.fromarray(scene.render_pose(pose, i))
                ImageDraw.Draw(image).text((6, 4), label, fill=(20, 20, 20))
                views.append(np.asarray(image))
            frames.append(np.concatenate(views, axis=1))
    finally:
        for scene in scenes:
            scene.close()
    return frames


def save_frames(frames: list[np.ndarray], path: str | Path, fps: int) -> Path:
    """Write frames to ``path`` (``.gif`` with Pillow, ``.mp4`` with the ``video``
    extra) at ``fps`` frames per second; returns the path.

    Raises
    ------
    VideoError
        Unknown file type, or the ``.mp4`` writer not installed.
    """
    path = check_video_path(path)
    writer = _mp4_writer() if path.suffix.lower() == ".mp4" else None
    path.parent.mkdir(parents=True, exist_ok=True)
    if writer is not None:
        writer(path, frames, fps=fps, macro_block_size=1)
    else:
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0)
    return path


def _mp4_writer() -> Callable[..., None]:
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary imageio needs for .mp4)
    except ImportError:
        raise VideoError(".mp4 needs the 'video' extra: pip install 'unicycle-twin[video]' "
                         "(or write a .gif)") from None
    return imageio.mimwrite

