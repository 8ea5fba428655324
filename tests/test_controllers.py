"""Survey PID and LQR on this robot's linear model (paper eqs. 20–22)."""

import numpy as np
import pytest
from scipy.signal import cont2discrete

from tests.paper_model import A_R, A_W, B_R, B_W
from twin.controllers import (
    AxisPid,
    Controller,
    PidGains,
    StateFeedback,
    SurveyLqr,
    SurveyPid,
    augment_with_wheel_angle,
    restoring_sign,
    survey_lqr_gain,
)

TS = 0.01


def test_restoring_sign_from_model():
    # Paper eq. 22: positive duty accelerates both angles negatively -> sign +1.
    assert restoring_sign(B_R[2, 0]) == 1.0 and restoring_sign(B_W[2, 0]) == 1.0


def test_pid_output_and_anti_windup():
    pid = AxisPid(PidGains(120.0, 400.0, 10.0), TS, 12.0, 1.0)
    assert pid(0.01, 0.1) == pytest.approx(120 * 0.01 + 10 * 0.1)
    assert pid.integral == pytest.approx(400 * TS * 0.01)
    pid.reset()
    for _ in range(100):
        v = pid(0.5, 0.0)  # 60 V demanded: saturated
    assert v == 12.0 and pid.integral == 0.0  # clamped: no windup
    pid(-0.05, 0.0)  # error back inside: integration resumes
    assert pid.integral != 0.0


def test_survey_pid_duty_is_volts_over_supply():
    c = SurveyPid(TS, (12.0, 12.0), (1.0, 1.0))
    x = np.array([0.0, 0.01, 0.0, 0.0, -0.01, 0.0])
    assert c(x) == pytest.approx([120 * 0.01 / 12, -300 * 0.01 / 12])
    assert isinstance(c, Controller)


def test_augmented_model_integrates_wheel_speed():
    a, b = augment_with_wheel_angle(A_R, B_R)
    assert a[2] == pytest.approx([0, 0, 0, 1]) and a[0, 1] == 1.0
    assert a[1, 0] == A_R[2, 1] and a[3, 3] == A_R[0, 0] and b[3, 0] == B_R[0, 0]


@pytest.mark.parametrize("a3,b3", [(A_R, B_R), (A_W, B_W)])
def test_survey_lqr_stabilizes_the_linear_model(a3, b3):
    # Riccati design: the closed loop Φ - ΓK of the design model must be Schur stable.
    k = survey_lqr_gain(a3, b3, 12.0, TS)
    a4, b4 = augment_with_wheel_angle(a3, b3 / 12.0)
    phi, gam, *_ = cont2discrete((a4, b4, np.eye(4), np.zeros((4, 1))), TS)
    assert np.max(np.abs(np.linalg.eigvals(phi - gam @ k))) < 1.0
    # The survey reports K on the angle of the order of -35..48 V/rad for its robots;
    # here it must at least oppose the fall (restoring sign).
    assert -k[0, 0] > 0


def test_survey_lqr_integrates_wheel_angle():
    c = SurveyLqr(np.array([0, 0, 1.0, 0]), np.array([0, 0, 0, 0]), TS, (12.0, 12.0))
    x = np.array([2.0, 0, 0, 0, 0, 0])  # rw_speed 2 rad/s
    assert c(x)[0] == 0.0  # wheel angle starts at 0
    assert c(x)[0] == pytest.approx(-TS * 2.0 / 12.0)
    c.reset()
    assert c(x)[0] == 0.0


def test_state_feedback_clips():
    k = np.zeros((2, 6))
    k[0, 1] = -100.0
    assert StateFeedback(k)(np.array([0, 0.5, 0, 0, 0, 0.0])) == pytest.approx([1.0, 0.0])


def test_a_run_is_the_same_bytes_with_or_without_the_design_cache():
    # The DLQR gain kept between runs (twin.controllers.DESIGNS) must not change a run:
    # a run designing afresh, one designing into an empty cache and one reading the
    # kept gain log the same bytes.
    from twin import runlog
    from twin.controllers import DESIGNS, DesignCache, make_controller
    from twin.loop import simulate
    from twin.params import Params

    params = Params()
    DESIGNS.clear()
    assert len(DESIGNS) == 0
    first = simulate(params, seconds=1.0, sensors="truth")
    assert len(DESIGNS) == 1
    kept = simulate(params, seconds=1.0, sensors="truth")
    fresh = simulate(params, seconds=1.0, sensors="truth",
                     controller=make_controller("lqr", params, designs=None))
    own = simulate(params, seconds=1.0, sensors="truth",
                   controller=make_controller("lqr", params, designs=DesignCache()))
    logs = {runlog.to_csv_text(r.rows) for r in (first, kept, fresh, own)}
    assert len(logs) == 1


def test_design_cache_hands_out_copies_and_forgets_the_oldest():
    from twin.controllers import DesignCache, lqr_gain_of
    from twin.params import Params

    cache = DesignCache(maxsize=2)
    a, b, c = (Params().replace({"lqr.max_angle_deg": d}) for d in (10.0, 15.0, 20.0))
    gain = cache.lqr_gain(a)
    gain[:] = 0.0  # a caller's copy: the kept gain is untouched
    assert np.array_equal(cache.lqr_gain(a), lqr_gain_of(a))
    cache.lqr_gain(b)
    cache.lqr_gain(c)
    assert len(cache) == 2  # a, the least recently used, was dropped
    cache.clear()
    assert len(cache) == 0


def test_serial_blas_limits_blas_to_one_thread_and_restores_it_across_threads():
    # The limit is the process's: inside, every BLAS library NumPy and SciPy loaded runs
    # on one thread; after, each is back to what it had. Two threads (a Dask worker's)
    # limiting at once must not leave it at one: unserialized, the second would save the
    # first's limit (1) and restore it after the first had restored the original.
    import threading

    from threadpoolctl import threadpool_info

    from twin.controllers import serial_blas

    def blas_threads() -> list[int]:
        return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]

    before = blas_threads()
    inside: list[list[int]] = []
    first_in, second_in, first_out = threading.Event(), threading.Event(), threading.Event()

    def first() -> None:
        with serial_blas():
            inside.append(blas_threads())
            first_in.set()
            second_in.wait(0.5)  # serialized, the second cannot be in: leave first
        first_out.set()

    def second() -> None:
        first_in.wait(10)
        with serial_blas():
            inside.append(blas_threads())
            second_in.set()
            first_out.wait(10)  # leave last

    threads = [threading.Thread(target=first), threading.Thread(target=second)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    assert before and inside == [[1] * len(before)] * 2
    assert blas_threads() == before
