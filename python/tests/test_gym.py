"""The Gymnasium environments: spaces, reward, episode ends, seeding, checks and vectors."""

from __future__ import annotations

from typing import Any, Dict, List, Tuple

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import shoal
import shoal.gym
from conftest import POOL


def small_camera() -> Dict[str, str]:
    return {
        "sensing.camera.renderer": "raycast",
        "sensing.camera.width_px": "96",
        "sensing.camera.height_px": "64",
    }


def episode(env: gym.Env[Any, Any], seed: int, steps: int) -> List[Tuple[bytes, float, bool, bool]]:
    """`steps` steps of seeded random actions after `reset(seed=seed)`."""
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [(np.asarray(obs).tobytes(), 0.0, False, False)]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append((np.asarray(obs).tobytes(), float(reward), terminated, truncated))
        if terminated or truncated:
            break
    return out


def test_both_ids_are_registered_on_import() -> None:
    assert shoal.gym.POOL_FORMATION_ID in gym.registry
    assert shoal.gym.SCENARIO_ID in gym.registry


def test_the_pool_formation_env_has_documented_spaces() -> None:
    env = gym.make("shoal/PoolFormation-v0")
    u = env.unwrapped
    assert isinstance(u, shoal.gym.ShoalEnv)
    assert u.sim.robot_ids == ["robot-1", "robot-2"]
    # The jets: f_x, f_y (+-0.69 N), f_z (+-1.18 N: the jets tilted by up to 10 deg) and
    # tau_z (+-0.062 N m) per robot.
    assert u.action_names == [
        "robot-1/force_x_n",
        "robot-1/force_y_n",
        "robot-1/force_z_n",
        "robot-1/torque_z_nm",
        "robot-2/force_x_n",
        "robot-2/force_y_n",
        "robot-2/force_z_n",
        "robot-2/torque_z_nm",
    ]
    assert isinstance(env.action_space, gym.spaces.Box) and env.action_space.dtype == np.float32
    np.testing.assert_allclose(env.action_space.high[:2], 0.6928, atol=1e-3)
    np.testing.assert_allclose(env.action_space.high[2], 4 * 1.7 * np.sin(np.radians(10.0)), rtol=1e-6)
    np.testing.assert_array_equal(env.action_space.low, -env.action_space.high)
    per_robot = len(shoal.gym.OWN_FEATURES) + 2 * len(shoal.gym.NEIGHBOUR_FEATURES)
    assert env.observation_space.shape == (2 * per_robot,) and per_robot == 30
    assert len(u.observation_names) == 2 * per_robot
    assert u.observation_names[0] == "robot-1/position_x_m"
    assert u.observation_names[14] == "robot-1/neighbour0/relative_position_x_m"
    assert u.sim.frame_source is None, "truth sensing: no camera"


def test_the_observation_is_the_robots_state_reference_error_and_nearest_bodies() -> None:
    env = gym.make("shoal/PoolFormation-v0")
    obs, info = env.reset(seed=1)
    sim = env.unwrapped.sim  # type: ignore[attr-defined]
    names = env.unwrapped.observation_names  # type: ignore[attr-defined]
    o = dict(zip(names, obs.tolist()))
    st = sim.state()
    np.testing.assert_allclose(
        [o["robot-1/position_x_m"], o["robot-1/position_y_m"]], st["position_m"][0, :2], atol=1e-6
    )
    assert info["t_s"] == 0.0 and info["contacts"] == 0
    # robot-1's nearest body at the start is robot-2 (1.04 m away), then the obstacle (2.0 m).
    for k, body in ((0, 1), (1, 2)):
        rel = st["position_m"][body] - st["position_m"][0]
        np.testing.assert_allclose(
            [o[f"robot-1/neighbour{k}/relative_position_{a}_m"] for a in "xyz"], rel, atol=1e-5
        )
    assert o["robot-1/neighbour0/present"] == 1.0 and o["robot-1/neighbour1/present"] == 1.0
    assert o["robot-1/neighbour0/clearance_m"] < o["robot-1/neighbour1/clearance_m"]


def test_missing_neighbours_are_zeros_with_the_flag_down() -> None:
    env = gym.make("shoal/PoolFormation-v0", neighbours=3)
    obs, _ = env.reset(seed=0)
    o = dict(zip(env.unwrapped.observation_names, obs.tolist()))  # type: ignore[attr-defined]
    assert o["robot-2/neighbour2/present"] == 0.0
    assert all(v == 0.0 for k, v in o.items() if k.startswith("robot-2/neighbour2/"))


def test_check_env_passes_for_every_flavour() -> None:
    check_env(gym.make("shoal/PoolFormation-v0").unwrapped)
    check_env(gym.make("shoal/PoolFormation-v0", robots=["robot-2"], neighbours=1).unwrapped)
    check_env(
        gym.make("shoal/PoolFormation-v0", camera=True, overrides=small_camera()).unwrapped,
        skip_render_check=True,
    )
    check_env(
        gym.make(
            "shoal/Scenario-v0", scenario="scenarios/crossing_obstacle.toml", overrides={"duration_s": 5}
        ).unwrapped
    )


def test_one_seed_gives_byte_identical_episodes() -> None:
    a = gym.make("shoal/Scenario-v0", scenario=POOL, overrides={"sensing.mode": "noisy"})
    b = gym.make("shoal/Scenario-v0", scenario=POOL, overrides={"sensing.mode": "noisy"})
    first = episode(a, seed=7, steps=400)
    assert len(first) == 401 and first[-1][3], "the whole 40 s episode, truncated at its end"
    assert episode(b, seed=7, steps=400) == first
    assert episode(a, seed=7, steps=400) == first, "and again after a reset"
    assert episode(a, seed=8, steps=20) != first[:21]


def test_reset_without_a_seed_follows_the_environments_generator() -> None:
    env = gym.make("shoal/Scenario-v0", scenario=POOL, overrides={"sensing.mode": "noisy"})
    env.reset(seed=3)
    s1 = env.unwrapped.sim.seed  # type: ignore[attr-defined]
    assert s1 == 3
    env.reset()
    s2 = env.unwrapped.sim.seed  # type: ignore[attr-defined]
    env.reset(seed=3)
    env.reset()
    assert env.unwrapped.sim.seed == s2 != s1  # type: ignore[attr-defined]


def test_the_episode_is_truncated_at_the_scenarios_end() -> None:
    env = gym.make("shoal/Scenario-v0", scenario=POOL, overrides={"sensing.mode": "truth", "duration_s": 1})
    env.reset(seed=0)
    ends = [env.step(np.zeros(env.action_space.shape, dtype=np.float32))[2:4] for _ in range(10)]
    assert ends == [(False, False)] * 9 + [(False, True)]
    with pytest.raises(shoal.SimulationError, match="finished"):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))


def test_a_contact_is_penalised_and_terminates() -> None:
    env = gym.make(
        "shoal/Scenario-v0",
        scenario=POOL,
        overrides={"sensing.mode": "truth", "robots[1].start_m": [0.19, 1.3, -0.3]},
    )
    env.reset(seed=0)
    push = np.array([0.0, -0.69, 0.0, 0.0, 0.0, 0.69, 0.0, 0.0], dtype=np.float32)  # robot-1 down, robot-2 up
    for step in range(100):
        _, reward, terminated, truncated, info = env.step(push)
        if terminated:
            break
    assert terminated and not truncated and info["contacts"] >= 1
    assert float(reward) < -99.0


def test_the_reward_is_minus_tracking_error_and_effort() -> None:
    env = gym.make("shoal/PoolFormation-v0", effort_weight=0.5, contact_penalty=0.0)
    env.reset(seed=0)
    action = np.array([0.1, 0.2, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
    _, reward, _, _, info = env.step(action)
    effort = 0.5 * float(np.sum(action.astype(np.float64) ** 2))
    assert float(reward) == pytest.approx(-(info["tracking_error_m"].sum() + effort), rel=1e-9)
    assert info["tracking_error_m"].shape == (2,)


def test_actions_are_clipped_to_the_box_and_nan_is_refused() -> None:
    env = gym.make("shoal/PoolFormation-v0", robots=["robot-1"])
    assert env.action_space.shape == (4,)
    env.reset(seed=0)
    env.step(np.array([5.0, -5.0, 0.0, 0.0], dtype=np.float32))
    sim = env.unwrapped.sim  # type: ignore[attr-defined]
    np.testing.assert_allclose(sim.observation("robot-1")["last_force_n"][:2], [0.6928, -0.6928], atol=1e-3)
    # robot-2 keeps the built-in MOAC-AMPC: it asks for a 20-step horizon.
    assert sim.observation("robot-2")["reference"]["position_m"].shape == (21, 3)
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([np.nan, 0.0, 0.0, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match="robots"):
        gym.make("shoal/PoolFormation-v0", robots=["robot-7"])


def test_camera_observations_are_frames_and_render_draws_now() -> None:
    env = gym.make("shoal/PoolFormation-v0", camera=True, overrides=small_camera(), render_mode="rgb_array")
    assert isinstance(env.observation_space, gym.spaces.Dict)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (64, 96, 3) and obs["image"].dtype == np.uint8
    assert env.unwrapped.sim.frame_source == "raycast (CPU)"  # type: ignore[attr-defined]
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.shape == (64, 96, 3)


def test_make_vec_runs_four_envs() -> None:
    envs = gym.make_vec("shoal/PoolFormation-v0", num_envs=4)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 60)
    for _ in range(5):
        obs, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
    assert len({row.tobytes() for row in obs}) == 4, "four seeds, four episodes"
    assert obs.shape == (4, 60) and rewards.shape == (4,) and np.all(np.isfinite(rewards))
    envs.close()


def test_make_vec_runs_in_subprocesses_too() -> None:
    envs = gym.make_vec("shoal/PoolFormation-v0", num_envs=2, vectorization_mode="async")
    sync = gym.make_vec("shoal/PoolFormation-v0", num_envs=2)
    a, _ = envs.reset(seed=5)
    b, _ = sync.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    assert envs.action_space.shape is not None
    action = np.zeros(envs.action_space.shape, dtype=np.float32)
    np.testing.assert_array_equal(envs.step(action)[0], sync.step(action)[0])
    envs.close()
    sync.close()
