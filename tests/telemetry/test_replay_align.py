"""Time alignment: lag by cross-correlation, clock drift, threshold files.

Expected values are the injected ones: a delay of known µs put between the logged duty
and the motion, a clock drift of known ppm in the host receive times. Tolerances: the
brief's 2 ms for the lag (a fifth of the 10 ms control period), 5 ppm for the drift
(minimum-latency envelope with 0.5 ms of latency spread over 20 s: 0.5 ms / 20 s
= 25 ppm worst case for one bin, averaged down by Theil–Sen over 20 bins).
"""

from __future__ import annotations

import numpy as np
import pytest

from telemetry.replay import ThresholdError, load_thresholds
from telemetry.replay.align import estimate_drift, estimate_lag
from twin import runlog
from twin.loop import ClosedLoop, paper_scenario
from twin.motor import Actuator
from twin.params import Params

P = Params()


def delayed_run(delay_us: int, seconds: float = 3.0) -> np.ndarray:
    """The twin's closed loop with the applied duty ``delay_us`` behind the logged one.

    Delays at physics resolution (1 ms): each physics step applies the duty logged
    ``delay_us`` earlier (zero-order hold) through the twin's actuator.
    """
    loop = ClosedLoop(P, sensors="truth", scenario=paper_scenario(-5.0, 5.0))
    sim = loop.sim
    n_sub, phys_us = P.timing.substeps, P.timing.physics_dt_us
    actuator = Actuator(P)
    duties: list[np.ndarray] = []
    rows = []
    for k in range(round(seconds / P.timing.control_dt)):
        x = sim.true_state()
        duties.append(np.asarray(loop.controller(x), dtype=float))
        row = runlog.empty(1)[0]
        row["t_us"], row["seq"] = k * P.timing.control_dt_us, k
        for j, s in enumerate(runlog.STATE_NAMES):
            row[f"true_{s}"] = x[j]
        row["duty_rw"], row["duty_wheel"] = duties[-1]
        rows.append(row)
        for i in range(n_sub):
            t_us = k * P.timing.control_dt_us + i * phys_us - delay_us
            d = duties[t_us // P.timing.control_dt_us] if t_us >= 0 else np.zeros(2)
            actuator.apply(sim, float(d[0]), float(d[1]), P.motor_rw.supply_voltage)
            sim.step()
    loop.close()
    return np.array(rows, dtype=runlog.DTYPE)


@pytest.mark.parametrize("delay_us", [0, 4000, 13000])
def test_lag_of_physical_delay_within_2ms(delay_us):
    lag = estimate_lag(delayed_run(delay_us), P)
    assert abs(lag.lag_us - delay_us) < 2000, lag
    assert lag.peak > 0.95


@pytest.mark.parametrize("shift_us", [2500, 7300])
def test_lag_of_subsample_shift_within_2ms(shift_us):
    """Duties shifted earlier in the log by a fraction of a period (linear interpolation of
    the sampled duty is the period average of a delayed zero-order hold)."""
    rows = delayed_run(0).copy()
    k = np.arange(len(rows), dtype=float)
    rows["duty_rw"] = np.interp(k + shift_us / P.timing.control_dt_us, k, rows["duty_rw"])
    lag = estimate_lag(rows, P)
    assert abs(lag.lag_us - shift_us) < 2000, lag


def test_drift_from_host_times():
    rng = np.random.default_rng(5)
    t_us = np.arange(0, 20_000_000, 10_000)
    ppm = 80.0
    host = 1.7e9 + t_us * 1e-6 / (1 + ppm * 1e-6) + rng.uniform(1e-3, 1.5e-3, len(t_us))
    host[::50] += 0.2  # host stalls: robust fit must ignore them
    d = estimate_drift(t_us, host)
    assert abs(d.ppm - ppm) < 5.0, d
    assert d.bins == 20


def test_no_host_times_gives_nan_drift():
    assert np.isnan(estimate_drift(np.arange(10) * 10000, None).ppm)


def test_threshold_file_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[thresholds\n")
    with pytest.raises(ThresholdError, match="not valid TOML") as exc:
        load_thresholds(bad)
    assert "\n" not in str(exc.value)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('[thresholds]\n"plant.*" = "tight"\n')
    with pytest.raises(ThresholdError, match="expected a finite number or false"):
        load_thresholds(wrong)
    with pytest.raises(ThresholdError, match=r"(?i)no such file"):
        load_thresholds(tmp_path / "missing.toml")
    ok = tmp_path / "ok.toml"
    ok.write_text('[thresholds]\n"plant.roll.h200ms.rmse" = 0.01\n"align.lag_ms" = false\n')
    th = load_thresholds(ok)
    assert th.lookup("plant.roll.h200ms.rmse") == 0.01
    assert th.lookup("align.lag_ms") is None
    assert th.lookup("plant.roll.h10ms.fit_pct") == 95.0  # default kept
