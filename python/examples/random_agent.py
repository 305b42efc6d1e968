"""The Gymnasium loop: a random agent in ``shoal/PoolFormation-v0``.

Each episode is the main job's 40 s pool run (400 steps of 0.1 s) with both robots driven by
uniformly random body forces and yaw torques within their jets' limits; it ends truncated at
40 s, or terminated at a contact. With ``--num-envs N`` the agent drives N environments at
once through ``gymnasium.make_vec`` (``--async`` runs them in subprocesses).

    python python/examples/random_agent.py [--episodes 3] [--num-envs 1] [--async]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import shoal  # noqa: F401  (registers the environments)


def single(episodes: int, seed: int) -> None:
    env = gym.make("shoal/PoolFormation-v0")
    env.action_space.seed(seed)
    steps, started = 0, time.perf_counter()
    for episode in range(episodes):
        obs, info = env.reset(seed=seed + episode)
        ret, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            ret += float(reward)
            steps += 1
            done = terminated or truncated
        end = "contact" if terminated else "time limit"
        print(f"episode {episode}: return {ret:9.2f} over {info['t_s']:4.1f} s ({end})")
    rate = steps / (time.perf_counter() - started)
    print(f"{steps} steps, {rate:.0f} steps/s")
    env.close()


def vector(episodes: int, seed: int, num_envs: int, asynchronous: bool) -> None:
    mode = "async" if asynchronous else "sync"
    envs = gym.make_vec("shoal/PoolFormation-v0", num_envs=num_envs, vectorization_mode=mode)
    envs.action_space.seed(seed)
    envs.reset(seed=seed)
    returns = np.zeros(num_envs)
    finished: list[float] = []
    steps, started = 0, time.perf_counter()
    while len(finished) < episodes:
        _, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
        returns += rewards
        steps += num_envs
        for i in np.flatnonzero(terminated | truncated):
            finished.append(float(returns[i]))
            returns[i] = 0.0
    rate = steps / (time.perf_counter() - started)
    print(f"{len(finished)} episodes, mean return {np.mean(finished):.2f}")
    print(f"{num_envs} {mode} envs: {steps} steps, {rate:.0f} steps/s")
    envs.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--num-envs", type=int, default=1)
    parser.add_argument("--async", dest="asynchronous", action="store_true")
    args = parser.parse_args()
    if args.num_envs == 1 and not args.asynchronous:
        single(args.episodes, args.seed)
    else:
        vector(args.episodes, args.seed, args.num_envs, args.asynchronous)


if __name__ == "__main__":
    main()
