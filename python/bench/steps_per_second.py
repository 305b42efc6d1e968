"""Control steps per second through Python, beside what Rust spends inside the same steps.

The main job's pool with ground-truth sensing, the whole 40 s run (400 control steps),
stepped from Python in the three ways ``benches/stepping.rs`` steps it from Rust (run both on
one machine to compare):

- ``builtin``: ``sim.step()`` with both robots on the scenario's MOAC-AMPC;
- ``pd_robot1``: robot-1 on a PD law written in Python (``python/examples/custom_controller.py``);
- ``commands``: both robots driven by ``set_command`` before every step.

For ``builtin`` and ``commands`` the run's own ``wall_time_s`` (Rust's time inside
``Simulation::step``) gives the binding's overhead from the same run. Then the Gymnasium
environment ``shoal/PoolFormation-v0`` (random actions): 1 env, and 4 through
``gymnasium.make_vec`` (sync, and async in subprocesses); and 2 simulations stepped by 2
Python threads (the GIL is released while stepping) against one after the other.

    python python/bench/steps_per_second.py [--repeats 5]

(from the repository's root, after ``pip install ./python gymnasium``). Each number is the
median of the repeats, with the best in brackets.
"""

from __future__ import annotations

import argparse
import statistics
import threading
import time
from typing import Callable, List, Tuple

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import shoal

POOL = "scenarios/pool_formation.toml"
TRUTH = {"sensing.mode": "truth"}


def pd(obs: shoal.Observation) -> Tuple[NDArray[np.float64], float]:
    error = obs["reference"]["position_m"][0] - obs["robot"]["position_m"]
    error_v = obs["reference"]["velocity_mps"][0] - obs["robot"]["velocity_mps"]
    return np.clip(10.0 * error + 8.0 * error_v, -0.6928, 0.6928), 0.0


def one_run(kind: str) -> Tuple[int, float, float]:
    """(steps, wall s through Python, wall s inside Rust's step) of one whole run."""
    sim = shoal.Simulation(POOL, overrides=TRUTH)
    if kind == "pd_robot1":
        sim.set_controller("robot-1", pd)
    push = np.array([0.1, 0.0, 0.0])
    started = time.perf_counter()
    if kind == "commands":
        while not sim.finished:
            sim.set_command("robot-1", push)
            sim.set_command("robot-2", push)
            sim.step()
    else:
        while not sim.finished:
            sim.step()
    wall = time.perf_counter() - started
    return sim.control_steps, wall, float(sim.summary()["wall_time_s"])


def env_rate(num_envs: int, mode: str, steps: int) -> float:
    """Environment steps per second (all envs together) over `steps` vector steps."""
    if num_envs == 1 and mode == "single":
        env = gym.make("shoal/PoolFormation-v0")
        env.reset(seed=0)
        env.action_space.seed(0)
        started = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        rate = steps / (time.perf_counter() - started)
        env.close()
        return rate
    envs = gym.make_vec("shoal/PoolFormation-v0", num_envs=num_envs, vectorization_mode=mode)
    envs.reset(seed=0)
    envs.action_space.seed(0)
    started = time.perf_counter()
    for _ in range(steps):
        envs.step(envs.action_space.sample())
    rate = num_envs * steps / (time.perf_counter() - started)
    envs.close()
    return rate


def threads_rate(n: int, threaded: bool) -> float:
    """Control steps per second of `n` builtin runs, on `n` threads or one after the other."""
    sims = [shoal.Simulation(POOL, overrides=TRUTH, seed=s) for s in range(n)]

    def work(sim: shoal.Simulation) -> None:
        while not sim.finished:
            sim.step()

    started = time.perf_counter()
    if threaded:
        threads = [threading.Thread(target=work, args=(s,)) for s in sims]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    else:
        for s in sims:
            work(s)
    return sum(s.control_steps for s in sims) / (time.perf_counter() - started)


def show(name: str, rates: List[float], extra: str = "") -> None:
    print(f"  {name:<34} {statistics.median(rates):8.0f} steps/s  ({max(rates):.0f}){extra}")


def repeat(n: int, f: Callable[[], float]) -> List[float]:
    return [f() for _ in range(n)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--env-steps", type=int, default=400)
    args = parser.parse_args()
    print(f"shoal {shoal.__version__}: {POOL}, truth sensing, 40 s = 400 control steps per run")
    for kind in ("builtin", "pd_robot1", "commands"):
        runs = [one_run(kind) for _ in range(args.repeats)]
        rates = [steps / wall for steps, wall, _ in runs]
        inside = [steps / rust for steps, _, rust in runs]
        overhead = statistics.median(wall / rust - 1.0 for _, wall, rust in runs)
        extra = ""
        if kind != "pd_robot1":
            extra = (
                f"; inside Rust's step {statistics.median(inside):.0f} steps/s,"
                f" Python's overhead {100 * overhead:.1f} %"
            )
        show(f"Simulation.step, {kind}", rates, extra)
    print("Gymnasium shoal/PoolFormation-v0 (random actions):")
    show("1 env", repeat(args.repeats, lambda: env_rate(1, "single", args.env_steps)))
    for mode in ("sync", "async"):
        show(f"4 envs, make_vec {mode}", repeat(args.repeats, lambda: env_rate(4, mode, args.env_steps // 4)))
    print("Python threads (builtin runs, GIL released while stepping):")
    show("2 runs one after the other", repeat(args.repeats, lambda: threads_rate(2, False)))
    show("2 runs on 2 threads", repeat(args.repeats, lambda: threads_rate(2, True)))


if __name__ == "__main__":
    main()
