"""MPU-6050 model: specific force, error model, determinism."""

import dataclasses
import math

import numpy as np
import pytest

from twin.imu import INT16_MAX, Mpu6050, point_acceleration, specific_force
from twin.kinematics import body_rotation as world_from_body
from twin.kinematics import tilt_from_specific_force
from twin.sensor_params import Imu

G = 9.8
TS = 0.01


def make(params: Imu, seed: int = 0) -> Mpu6050:
    return Mpu6050(params, TS, np.random.default_rng(seed), G)


def test_specific_force_at_rest_and_in_free_fall():
    # Closed form: at rest f = R^T (0, 0, g); in free fall (a = g_vec) f = 0.
    R = world_from_body(0.1, -0.2)
    f = specific_force(np.zeros(3), R, G)
    assert f == pytest.approx(G * np.array([-math.sin(-0.2) * math.cos(0.1),
                                            math.sin(0.1), math.cos(-0.2) * math.cos(0.1)]))
    assert specific_force(np.array([0.0, 0.0, -G]), R, G) == pytest.approx(np.zeros(3))
    assert tilt_from_specific_force(*f) == pytest.approx((0.1, -0.2))


def test_point_acceleration_tangential_and_centripetal():
    # Closed form for r = (0, 0, h): α × r = (α_y h, -α_x h, 0), ω × (ω × r) = -ω_y² h z.
    h = 0.18
    a = point_acceleration(np.zeros(3), np.array([0.0, 3.0, 0.0]), np.array([0.0, 2.0, 0.0]),
                           np.array([0.0, 0.0, h]))
    assert a == pytest.approx([3.0 * h, 0.0, -4.0 * h])


def test_accelerometer_sees_linear_acceleration():
    # A body upright and momentarily still, pitching with angular acceleration α about
    # the axle while the axle accelerates forward at a: the IMU at height h feels
    # f_x = a + α h (tangential plus travel). A gravity-only model would read f_x = 0
    # and the accelerometer pitch would be 0; here it must be atan2(-(a + α h), g).
    imu = dataclasses.replace(Imu().ideal(), mount_z=0.18632)
    alpha, a_travel = 4.0, 0.5
    r = np.array([imu.mount_x, imu.mount_y, imu.mount_z])
    acc = point_acceleration(np.array([a_travel, 0.0, 0.0]), np.array([0.0, alpha, 0.0]),
                             np.zeros(3), r)
    f = specific_force(acc, np.eye(3), G)
    counts = make(imu).sample(np.zeros(3), f)
    expected_fx = a_travel + alpha * imu.mount_z
    assert counts[0] == pytest.approx(expected_fx * imu.accel_lsb_per_m_s2(G))
    fx, fy, fz = counts[:3] / imu.accel_lsb_per_m_s2(G)
    pitch_acc = tilt_from_specific_force(fx, fy, fz)[1]
    assert pitch_acc == pytest.approx(math.atan2(-expected_fx, G))
    assert abs(pitch_acc) > math.radians(5.0)  # a gravity-only model reads 0 here


def test_noise_std_matches_density_times_sqrt_bandwidth():
    # Statistical bound: the sample std of n normal draws has relative std 1/sqrt(2n)
    # (0.5 % for n = 20000); 3 % is six of those. Quantization adds LSB/sqrt(12).
    p = dataclasses.replace(Imu(), gyro_bias_sigma=0.0, gyro_bias_walk=0.0,
                            accel_bias_sigma=0.0, accel_bias_walk=0.0,
                            gyro_scale_tolerance=0.0, accel_scale_tolerance=0.0)
    imu = make(p, 1)
    f = np.array([0.0, 0.0, G])
    x = np.array([imu.sample(np.zeros(3), f) for _ in range(20000)])
    want_a = math.hypot(p.accel_noise_sigma(G) * p.accel_lsb_per_m_s2(G), math.sqrt(1 / 12))
    want_g = math.hypot(p.gyro_noise_sigma * p.gyro_lsb_per_rad_s, math.sqrt(1 / 12))
    assert x[:, :3].std(axis=0) == pytest.approx([want_a] * 3, rel=0.03)
    assert x[:, 3:].std(axis=0) == pytest.approx([want_g] * 3, rel=0.03)
    assert np.all(x == np.rint(x))


def test_saturation_and_range():
    imu = make(Imu().ideal())
    c = imu.sample(np.array([10.0, 0.0, 0.0]), np.array([0.0, 0.0, 3 * G]))
    # 10 rad/s = 573 deg/s > 250 deg/s full scale; 3 g > 2 g full scale.
    assert c[3] == INT16_MAX and c[2] == INT16_MAX


def test_bias_random_walk_variance():
    # Closed form: after n steps the walk's variance is n dt w^2 (w in SI per sqrt(s)).
    p = dataclasses.replace(Imu().ideal(), gyro_bias_walk=0.1)
    n, runs = 100, 400
    ends = []
    for s in range(runs):
        imu = make(p, s)
        for _ in range(n):
            imu.sample(np.zeros(3), np.array([0.0, 0.0, G]))
        ends.append(imu.bias[3])
    want = math.radians(0.1) * math.sqrt(n * TS)
    # std of the sample std for 400 draws ~ 3.5 %; allow 15 %.
    assert np.std(ends) == pytest.approx(want, rel=0.15)


def test_latency_delays_whole_samples():
    p = dataclasses.replace(Imu().ideal(), latency_samples=2)
    imu = make(p)
    out = [imu.sample(np.array([0.0, 0.0, float(k)]), np.zeros(3))[5] for k in range(5)]
    lsb = p.gyro_lsb_per_rad_s
    assert out == pytest.approx([0.0, 0.0, 0.0, lsb, 2 * lsb])


def test_dlpf_lag_time_constant():
    # First-order lag with tau = datasheet delay (DLPF_CFG=6: gyro 18.6 ms): after a
    # step, sample k reads 1 - exp(-k Ts / tau).
    p = dataclasses.replace(Imu().ideal(), dlpf_cfg=6, dlpf_lag=True)
    imu = make(p)
    imu.sample(np.zeros(3), np.zeros(3))
    y = imu.sample(np.array([0.0, 1.0, 0.0]), np.zeros(3))[4] / p.gyro_lsb_per_rad_s
    assert y == pytest.approx(1 - math.exp(-TS / 0.0186))


def test_mounting_orientation_rotates_readings():
    # Sensor yawed 90 deg on the body: body x rate appears on sensor -y.
    p = dataclasses.replace(Imu().ideal(), mount_yaw_deg=90.0)
    imu = make(p)
    c = imu.sample(np.array([1.0, 0.0, 0.0]), np.zeros(3))
    assert c[3:] / p.gyro_lsb_per_rad_s == pytest.approx([0.0, -1.0, 0.0], abs=1e-12)
    _f, w = imu.to_si(c)
    assert w == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)


def test_same_seed_same_readings_other_seed_differs():
    def run(seed):
        imu = make(Imu(), seed)
        return np.array([imu.sample(np.zeros(3), np.array([0, 0, G])) for _ in range(50)])

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))
