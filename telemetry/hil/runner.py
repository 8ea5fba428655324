"""One run of the twin with a firmware in the loop: :func:`run_hil`."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from telemetry.hil.firmware import FirmwareFault, FirmwareInLoop, HilStats
from telemetry.hil.link import JournalledLink, Link
from telemetry.journal import JournalWriter
from twin import runlog
from twin.loop import ClosedLoop, paper_scenario
from twin.params import Params
from twin.scenario import Scenario


@dataclass(frozen=True)
class HilResult:
    """A finished run in the loop.

    ``rows`` is the run log (one row per run frame answered; the duties are the
    firmware's, the estimate columns the twin's own estimator); ``fault`` is the
    firmware fault that ended the run early, None if it ran to the end or fell.
    """

    rows: np.ndarray
    fell: bool
    seconds: float
    wall_seconds: float
    stats: HilStats
    fault: str | None
    firmware: FirmwareInLoop
    journal: Path
    params: Params

    @property
    def rt_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.seconds / self.wall_seconds if self.wall_seconds > 0 else float("inf")


def run_hil(link: Link, journal_path: str | Path, params: Params | None = None, *,
            seconds: float = 10.0, seed: int = 0, scenario: Scenario | None = None,
            mode: str = "lockstep", timeout_s: float = 10.0, hold_periods: int = 5,
            on_row: Callable[[np.void], None] | None = None) -> HilResult:
    """Run the twin's closed loop with the firmware behind ``link`` as its controller.

    The twin's GY-86 sensor model reads the robot (``seed`` seeds it), the firmware
    answers each reading (:class:`~telemetry.hil.firmware.FirmwareInLoop`), and its
    duties go through the twin's actuator chain and motor model. Every byte both ways
    goes to a new journal at ``journal_path`` (replaced if it exists), which is closed,
    with a ``close`` event naming any fault, however the run ends. ``link`` is closed.

    A :class:`~telemetry.hil.firmware.FirmwareFault` ends the run early and is
    reported in :attr:`HilResult.fault`; the rows made before it are kept. ``on_row``
    gets each run row's values as they are made (:meth:`twin.loop.ClosedLoop.step`).
    """
    params = params or Params()
    scenario = scenario if scenario is not None else paper_scenario()
    journal_path = Path(journal_path)
    try:
        journal_path.unlink(missing_ok=True)
        journal = JournalWriter(journal_path)
    except OSError:
        link.close()
        raise
    jlink = JournalledLink(link, journal)
    journal.event("open", port=getattr(link, "path", ""), mode=mode, hil=True)
    fw = FirmwareInLoop(jlink, params, mode=mode, timeout_s=timeout_s,
                        hold_periods=hold_periods)
    values: list[np.void] = []
    fault: str | None = None
    fell = False
    start = time.perf_counter()
    loop: ClosedLoop | None = None
    try:
        loop = ClosedLoop(params, controller=fw, sensors="gy86", seed=seed,
                          scenario=scenario)
        for _ in range(round(seconds * 1e6 / params.timing.control_dt_us)):
            values.append(loop.step())
            if on_row is not None:
                on_row(values[-1])
            if loop.fell:
                fell = True
                break
    except FirmwareFault as exc:
        fault = str(exc)
    finally:
        wall = time.perf_counter() - start
        if loop is not None:
            loop.close()
        jlink.close(frames=fw.stats.frames, commands=fw.stats.commands, fault=fault)
    rows = np.array(values, dtype=runlog.DTYPE) if values else runlog.empty(0)
    return HilResult(rows, fell, len(rows) * params.timing.control_dt, wall, fw.stats,
                     fault, fw, journal_path, params)
