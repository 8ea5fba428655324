"""The Kalman estimator: convergence, bias tracking, NEES consistency, float32 mode."""

import dataclasses
import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy.stats import chi2

from twin.estimator import Estimator, TiltFilters, axis_noise
from twin.imu import Mpu6050, specific_force
from twin.kalman_schedule import GainSchedules
from twin.kinematics import body_rotation as world_from_body
from twin.params import Params

G = 9.8


def own_model_params() -> Params:
    """GY-86 noise and gyro bias (constant + walk), IMU at the rotation centre, and the
    errors the filter does not model (scale, accelerometer bias) switched off."""
    return Params().replace({
        "imu.mount_z": 0.0, "imu.gyro_scale_tolerance": 0.0,
        "imu.accel_scale_tolerance": 0.0, "imu.accel_bias_sigma": 0.0,
        "imu.accel_bias_walk": 0.0, "imu.gyro_bias_sigma": 2.0,
    })


def run(params: Params, seed: int, n: int, amp=(0.03, 0.03), freq=(0.2, 0.13)):
    """Slow sinusoidal roll and pitch of a body rotating about the IMU.

    Returns truth (n, 4) [roll, roll bias, pitch, pitch bias], estimates (n, 4), P (n,4,4).
    """
    ts = params.timing.control_dt
    imu = Mpu6050(params.imu, ts, np.random.default_rng(seed), G)
    est = Estimator(params)
    truth, xs, ps = [], [], []
    for k in range(n):
        t = k * ts
        w1, w2 = 2 * math.pi * freq[0], 2 * math.pi * freq[1]
        roll, pitch = amp[0] * math.sin(w1 * t), amp[1] * math.sin(w2 * t + 1.0)
        droll, dpitch = amp[0] * w1 * math.cos(w1 * t), amp[1] * w2 * math.cos(w2 * t + 1.0)
        omega = np.array([math.cos(pitch) * droll, dpitch, math.sin(pitch) * droll])
        f = specific_force(np.zeros(3), world_from_body(roll, pitch), G)
        b = imu.bias[3:].copy()  # bias used by this sample (body = sensor frame)
        counts = imu.sample(omega, f)
        x = est.update(counts, 0, 0)
        truth.append([roll, b[0], pitch, b[1]])
        xs.append([x[1], est.roll_filter.x[1], x[4], est.pitch_filter.x[1]])
        ps.append(est.covariance())
    return np.array(truth), np.array(xs), np.array(ps)


def test_static_tilt_converges_with_ideal_sensors():
    p = dataclasses.replace(Params(), imu=Params().imu.ideal())
    truth, xs, _ = run(p, 0, 50, amp=(0.0, 0.0))
    # Ideal sensors: accelerometer angle is exact -> estimate exact to rounding.
    assert xs[-1, [0, 2]] == pytest.approx(truth[-1, [0, 2]], abs=1e-9)


def test_gyro_bias_is_estimated():
    # 2 deg/s residual bias (one sigma of the test's parameters); after 30 s the bias
    # estimate must be within 3 sigma of its own posterior std.
    truth, xs, ps = run(own_model_params(), 7, 3000)
    err = xs[-1] - truth[-1]
    assert abs(err[1]) < 3 * math.sqrt(ps[-1, 1, 1])
    assert abs(err[3]) < 3 * math.sqrt(ps[-1, 3, 3])
    assert abs(truth[-1, 1]) > 5 * math.sqrt(ps[-1, 1, 1])  # a bias was really there


def test_nees_inside_chi2_band_over_seeds():
    # Monte-Carlo consistency (Bar-Shalom, Li & Kirubarajan, Sec. 5.4): with N runs the
    # seed-averaged NEES of the 2-state axis filter, N * mean, is chi2 with 2N degrees
    # of freedom when the filter's model is the truth's. Checked at 20 times across the
    # run; the two-sided 99 % band must hold at >= 90 % of them (a few excursions are
    # expected at 99 % per point with correlated samples; a mis-sized R or Q fails all).
    n_runs, n_steps = 40, 600
    params = own_model_params()
    eps = []
    for seed in range(n_runs):
        truth, xs, ps = run(params, 1000 + seed, n_steps)
        e = xs - truth
        for ax in (slice(0, 2), slice(2, 4)):
            ee, pp = e[:, ax], ps[:, ax, ax]
            eps.append(np.einsum("ki,kij,kj->k", ee, np.linalg.inv(pp), ee))
    eps = np.array(eps)  # (2 n_runs, n_steps)
    lo, hi = chi2.ppf([0.005, 0.995], 2 * eps.shape[0]) / eps.shape[0]
    times = np.linspace(50, n_steps - 1, 20).astype(int)
    mean = eps[:, times].mean(axis=0)
    inside = np.mean((mean > lo) & (mean < hi))
    assert inside >= 0.9, (lo, hi, mean)


def test_float32_mode_is_single_precision_and_close():
    p64 = Params()
    p32 = p64.replace({"estimator.float32": True})
    _, x64, _ = run(p64, 5, 300)
    _, x32, _ = run(p32, 5, 300)
    est = Estimator(p32)
    assert est.roll_filter.P.dtype == np.float32
    # float32 epsilon 1.2e-7 over 300 steps of O(0.1) rad: ~1e-5 rad worst case.
    assert np.max(np.abs(x32 - x64)) < 1e-4
    assert not np.array_equal(x32, x64)


def test_wheel_speed_adds_pitch_rate_to_joint_speed():
    est = Estimator(Params().replace({"encoders.speed_lpf_cutoff_hz": 0.0}))
    lsb_g = Params().imu.gyro_lsb_per_rad_s
    counts = np.array([0, 0, 16384, 0, 0.5 * lsb_g, 0])
    est.update(counts, 0, 0)
    x = est.update(counts, 13, 21)
    rad = 2 * math.pi / 1320 / 0.01
    assert x[0] == pytest.approx(13 * rad)
    assert x[3] == pytest.approx(21 * rad + x[5])


def per_axis_filterpy(noise, ts: float, dtype) -> list[KalmanFilter]:
    """Two plain 2-state filterpy filters, the textbook form of one tilt axis each."""
    axes = []
    for _ in range(2):
        kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        kf.F = np.array([[1.0, -ts], [0.0, 1.0]], dtype=dtype)
        kf.B = np.array([[ts], [0.0]], dtype=dtype)
        kf.H = np.array([[1.0, 0.0]], dtype=dtype)
        kf.Q = np.diag([noise.q_angle, noise.q_bias]).astype(dtype)
        kf.R = np.array([[noise.r_angle]], dtype=dtype)
        # filterpy's identity is float64 and has no constructor argument; a float32
        # reference must have a float32 one, or numpy promotes P to float64.
        kf._I = np.eye(2, dtype=dtype)
        kf.P = np.diag([noise.r_angle, noise.p0_bias]).astype(dtype)
        axes.append(kf)
    return axes


@pytest.mark.parametrize(("dtype", "steps"), [(np.float64, 9000), (np.float32, 3700)])
def test_joint_tilt_filter_is_bit_identical_to_one_filter_per_axis(dtype, steps):
    # TiltFilters runs both axes in one block-diagonal twin.kalman filter and takes each
    # step's gain from the shared schedule once a filter has computed it. Every value
    # must be the one a separate 2-state filterpy filter per axis (np.linalg.inv, full
    # predict and update) computes: on the first run (schedule being recorded), on a
    # second run (schedule replayed), past the recursion's fixed point (reached after
    # ~8900 updates in float64, ~3600 in float32: measured, and asserted below), and
    # with no schedule at all (every step in full).
    noise, ts = axis_noise(Params()), 0.01
    schedules = GainSchedules()
    for run in range(3):
        joint = TiltFilters(noise, ts, dtype, schedules if run < 2 else None)
        axes = per_axis_filterpy(noise, ts, dtype)
        rng = np.random.default_rng(3 + run)
        last = [0.0, 0.0]
        for k in range(steps):
            rates = (rng.normal(size=2) * rng.choice([1e-3, 1.0, 10.0])).tolist()
            angles = (rng.normal(size=2) * 0.1).tolist()
            got = joint.step(rates[0], rates[1], angles[0], angles[1])
            want = []
            for i, kf in enumerate(axes):
                if k == 0:
                    kf.x = np.array([[angles[i]], [0.0]], dtype=dtype)
                else:
                    cast = np.dtype(dtype).type
                    kf.predict(u=np.array([[0.5 * (cast(rates[i]) + cast(last[i]))]],
                                          dtype=dtype))
                    kf.update(np.array([[angles[i]]], dtype=dtype))
                want += kf.x[:, 0].tolist()
            last = rates
            assert np.array_equal(np.array(got), np.array(want)), (run, k)
            for i, kf in enumerate(axes):
                assert np.array_equal(joint.P[2 * i:2 * i + 2, 2 * i:2 * i + 2], kf.P), (run, k)
        schedule = schedules.schedule((noise, ts, np.dtype(dtype)))
        assert schedule.fixed_point is not None and schedule.fixed_point < steps - 1
        assert len(schedule) == schedule.fixed_point + 1
    assert len(schedules) == 1


def test_a_sensed_run_is_the_same_bytes_whether_it_records_or_replays_the_gains():
    # The first GY-86 run after SCHEDULES.clear() computes every Kalman step in full and
    # records the gains; the next one replays them. Their logs must be the same bytes
    # (the step-by-step equality with filterpy and with no schedule is tested above).
    from twin import runlog
    from twin.kalman_schedule import SCHEDULES
    from twin.loop import simulate

    SCHEDULES.clear()
    recording = simulate(Params(), seconds=1.0, seed=2)
    assert len(SCHEDULES) == 1
    replaying = simulate(Params(), seconds=1.0, seed=2)
    assert runlog.to_csv_text(recording.rows) == runlog.to_csv_text(replaying.rows)
