"""The Gymnasium environment: Gymnasium's own checker, the same run as ``twin simulate``,
seeding, domain randomization, observation modes, rendering and vectorization."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from twin.controllers import make_controller  # noqa: E402
from twin.envs import ENV_ID, EPISODE_SECONDS, UnicycleTwinEnv  # noqa: E402
from twin.loop import simulate  # noqa: E402
from twin.params import Params  # noqa: E402

INFINITE_BOUNDS = "infinity"
"""Gymnasium's checker warns about every unbounded Box; the state has no honest bound
(the estimate and the wheel speeds are not clipped), so that warning is expected."""


def _check(env: gymnasium.Env) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=False)
    unexpected = [str(w.message) for w in caught if INFINITE_BOUNDS not in str(w.message)]
    assert unexpected == []


@pytest.mark.parametrize("observation", ["estimate", "sensors", "truth"])
def test_gymnasiums_checker_passes_on_the_registered_id(observation):
    # check_env raises on any breach of the API (spaces, reset/step signatures, seeding
    # determinism, fresh arrays); every warning but the unbounded-Box one fails too
    env = gymnasium.make(ENV_ID, observation=observation, render_mode="rgb_array",
                         width=64, height=48)
    try:
        _check(env)
    finally:
        env.close()


def test_registration_sets_the_time_limit_and_the_frame_rate():
    # the time limit is twin simulate's default run (10 s) at the control rate (100 Hz)
    spec = gymnasium.spec(ENV_ID)
    assert spec.max_episode_steps == round(EPISODE_SECONDS / Params().timing.control_dt)
    assert UnicycleTwinEnv.metadata["render_fps"] == round(1 / Params().timing.control_dt)


@pytest.mark.parametrize(("observation", "sensors"), [("estimate", "gy86"),
                                                      ("truth", "truth")])
def test_the_lqr_controller_driving_the_env_makes_twin_simulates_run(observation, sensors):
    # The environment is the same ClosedLoop with the agent in the controller's place,
    # and reset's info["seed"] is the run seed: the LQR acting on the observation must
    # reproduce twin simulate's run log byte for byte (no tolerance: same code, same
    # seed, same order of operations), to the time limit.
    env = gymnasium.make(ENV_ID, observation=observation, sensors=sensors)
    controller = make_controller("lqr", Params())
    obs, info = env.reset(seed=11)
    steps, truncated, terminated = 0, False, False
    while not (terminated or truncated):
        obs, _reward, terminated, truncated, _ = env.step(controller(obs))
        steps += 1
    log = env.unwrapped.episode_log()
    env.close()
    run = simulate(seed=info["seed"], seconds=EPISODE_SECONDS, sensors=sensors)
    assert truncated and not terminated and not run.fell
    assert steps == len(run.rows)
    assert log.tobytes() == run.rows.tobytes()


def _episode(env: gymnasium.Env, seed: int | None, steps: int) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rng = np.random.default_rng(0)  # the same actions for every episode compared
    for _ in range(steps):
        out.append(env.step(rng.uniform(-0.3, 0.3, 2))[0])
    return out


def test_one_seed_reproduces_an_episode_bit_for_bit_and_another_differs():
    env = gymnasium.make(ENV_ID)
    first = _episode(env, 5, 20)
    again = _episode(env, 5, 20)
    other = _episode(env, 6, 20)
    unseeded = _episode(env, None, 20)  # continues the generator: a new episode
    env.close()
    assert all(a.tobytes() == b.tobytes() for a, b in zip(first, again, strict=True))
    # sensor noise differs from the first reading on
    assert first[1].tobytes() != other[1].tobytes()
    assert first[1].tobytes() != unseeded[1].tobytes()


def test_observations_are_fresh_arrays():
    env = gymnasium.make(ENV_ID)
    obs, _ = env.reset(seed=1)
    kept = obs.copy()
    obs[:] = 1e9  # the caller scribbling on it changes nothing in the env
    nxt, *_ = env.step(np.zeros(2))
    again, _ = env.reset(seed=1)
    env.close()
    assert again.tobytes() == kept.tobytes()
    assert np.all(np.abs(nxt) < 1e3)


def test_randomization_redraws_parameters_and_the_release_tilt_each_reset():
    ranges = {"robot.body_mass": {"low": 1.1, "high": 1.4},
              "motor_rw.resistance": {"low": 0.4, "high": 0.9, "dist": "loguniform"},
              "roll0_deg": {"low": -4.0, "high": 4.0}}
    env = gymnasium.make(ENV_ID, observation="truth", randomize=ranges)
    draws = []
    for _ in range(3):
        obs, info = env.reset(seed=None if draws else 2)
        inner = env.unwrapped
        drawn = info["randomized"]
        assert set(drawn) == set(ranges)
        for name, value in drawn.items():
            assert ranges[name]["low"] <= value <= ranges[name]["high"]
        # the episode runs with what was drawn: parameters, and the released roll
        assert inner.episode_params.robot.body_mass == drawn["robot.body_mass"]
        assert inner.episode_params.motor_rw.resistance == drawn["motor_rw.resistance"]
        assert obs[1] == pytest.approx(np.deg2rad(drawn["roll0_deg"]), abs=1e-9)
        draws.append(drawn)
    _, info = env.reset(seed=2)
    env.close()
    assert len({d["robot.body_mass"] for d in draws}) == 3
    assert info["randomized"] == draws[0]


@pytest.mark.parametrize(("ranges", "message"), [
    ({"robot.no_such": {"low": 0.0, "high": 1.0}}, "unknown parameter"),
    ({"robot.body_mass": {"low": 2.0, "high": 1.0}}, "need low < high"),
    ({"robot.body_mass": {"low": -1.0, "high": 1.0}}, "body_mass"),
    ({"robot.body_mass": {"low": 1.0, "high": 2.0, "dist": "normal"}}, "uniform"),
])
def test_a_bad_randomization_fails_at_make(ranges, message):
    with pytest.raises(ValueError, match=message):
        UnicycleTwinEnv(randomize=ranges)


def test_sensor_observations_are_the_logged_counts():
    env = gymnasium.make(ENV_ID, observation="sensors")
    obs, _ = env.reset(seed=3)
    env.step(np.zeros(2))
    log = env.unwrapped.episode_log()
    env.close()
    assert obs["imu"].dtype == np.int32 and obs["encoders"].dtype == np.int64
    row = log[0]  # the readings the first step was taken on
    assert obs["imu"].tolist() == [row[f"imu_{a}"] for a in ("ax", "ay", "az", "gx", "gy",
                                                             "gz")]
    assert obs["encoders"].tolist() == [row["enc_rw"], row["enc_wheel"]]
    # upright, the accelerometer z axis reads +1 g: positive counts
    assert obs["imu"][2] > 0


def test_truth_with_sensors_off_refuses_an_estimate():
    with pytest.raises(ValueError, match="needs sensors"):
        UnicycleTwinEnv(observation="estimate", sensors="truth")


def test_resets_reuse_the_built_world():
    env = UnicycleTwinEnv(observation="truth", sensors="truth")
    env.reset(seed=0)
    first = env.loop.sim
    env.reset(seed=0)
    assert env.loop.sim is first
    env.close()
    assert env.loop is None


def test_rgb_array_render_is_an_image_of_the_robot():
    env = gymnasium.make(ENV_ID, render_mode="rgb_array", width=80, height=60)
    env.reset(seed=0)
    frame = env.render()
    env.step(np.zeros(2))
    later = env.render()
    env.close()
    assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8
    # something is drawn (not one flat colour), and the robot moved between the frames
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10
    assert later.tobytes() != frame.tobytes()


def test_make_vec_runs_the_seeded_envs():
    # make_vec seeds env i with seed + i (Gymnasium's rule): env 0 is the single env
    vec = gymnasium.make_vec(ENV_ID, num_envs=2)
    obs, _ = vec.reset(seed=4)
    stepped, rewards, *_ = vec.step(np.zeros((2, 2)))
    vec.close()
    single = gymnasium.make(ENV_ID)
    one, _ = single.reset(seed=4)
    single.close()
    assert obs.shape == (2, 6) and stepped.shape == (2, 6) and rewards.shape == (2,)
    assert obs[0].tobytes() == one.tobytes()
    assert obs[0].tobytes() != obs[1].tobytes()


def test_reward_and_termination_follow_the_documented_rule():
    # docs/gym.md: r = 1 − (φ² + ψ²)/φ_max² − 0.01 (u_r² + u_w²) on the state sensed after
    # the step; terminated once |φ| or |ψ| passes the fall angle (params.run.fall_angle_deg).
    # Doing nothing from the paper's 5° release, the robot falls.
    env = gymnasium.make(ENV_ID, observation="truth", sensors="truth")
    env.reset(seed=0)
    limit = np.deg2rad(Params().run.fall_angle_deg)
    duty = np.array([0.2, -0.1])
    terminated, steps = False, 0
    while not terminated:
        obs, reward, terminated, truncated, _ = env.step(duty)
        steps += 1
        expected = 1 - (obs[1] ** 2 + obs[4] ** 2) / limit**2 - 0.01 * float(duty @ duty)
        assert reward == pytest.approx(expected, rel=1e-12)
        assert not truncated
    assert max(abs(obs[1]), abs(obs[4])) > limit
    assert steps < env.spec.max_episode_steps
    with pytest.raises(RuntimeError, match="fell"):
        env.unwrapped.step(duty)
    env.close()
