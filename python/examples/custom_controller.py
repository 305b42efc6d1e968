"""A controller written in Python: a PD law flying robot-1 of the main job's pool.

robot-1 is flown by the PD law below; robot-2 keeps the scenario's built-in MOAC-AMPC.
Sensing is ground truth (``sensing.mode = truth``), so the law sees the true state; the
same run with the built-in controller on both robots is printed beside it.

    python python/examples/custom_controller.py [--seed N]

(run from the repository's root, after ``pip install ./python``).
"""

from __future__ import annotations

import argparse
from typing import Dict, Optional, Tuple

import numpy as np
from numpy.typing import NDArray

import shoal

SCENARIO = "scenarios/pool_formation.toml"


class Pd:
    """PD on the reference's first sample: f = kp (p_ref - p) + kd (v_ref - v), clipped to what
    the jets make in every direction. Any callable ``f(observation) -> (force_n,
    torque_z_nm)`` is a controller; a class holds gains (or state) of its own."""

    def __init__(self, kp_npm: float, kd_nspm: float, max_force_n: float) -> None:
        self.kp_npm = kp_npm
        self.kd_nspm = kd_nspm
        self.max_force_n = max_force_n

    def __call__(self, obs: shoal.Observation) -> Tuple[NDArray[np.float64], float]:
        error_m = obs["reference"]["position_m"][0] - obs["robot"]["position_m"]
        error_mps = obs["reference"]["velocity_mps"][0] - obs["robot"]["velocity_mps"]
        force_n = self.kp_npm * error_m + self.kd_nspm * error_mps
        return np.clip(force_n, -self.max_force_n, self.max_force_n), 0.0


def fly(seed: Optional[int], controller: Optional[Pd]) -> Dict[str, float]:
    sim = shoal.Simulation(SCENARIO, overrides={"sensing.mode": "truth"}, seed=seed)
    if controller is not None:
        sim.set_controller("robot-1", controller)
    while not sim.finished:
        sim.step()
    s = sim.summary()
    robot = s["robots"][0]
    to_obstacle = next(p for p in s["pairs"] if (p["a"], p["b"]) == ("robot-1", "obstacle-1"))
    return {
        "tracking_rmse_m": robot["tracking_rmse_m"],
        "path_length_m": robot["path_length_m"],
        "control_effort_ns": robot["control_effort_ns"],
        "min_clearance_to_obstacle_m": to_obstacle["min_clearance_m"],
        "contacts": s["contacts"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=None, help="the scenario's seed by default")
    args = parser.parse_args()
    limits = shoal.Simulation(SCENARIO, overrides={"sensing.mode": "truth"}).command_limits("robot-1")
    pd = Pd(kp_npm=10.0, kd_nspm=8.0, max_force_n=float(limits["force_max_n"][0]))
    builtin, mine = fly(args.seed, None), fly(args.seed, pd)
    print(f"robot-1 in {SCENARIO} (truth sensing)   built-in MOAC-AMPC   Python PD")
    for key in builtin:
        print(f"  {key:<32} {builtin[key]:>14.4g} {mine[key]:>14.4g}")
    assert mine["contacts"] == 0, "the PD law touched something"


if __name__ == "__main__":
    main()
