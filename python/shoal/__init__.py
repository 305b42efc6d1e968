"""shoal: a simulator of teams of bionic underwater spherical robots (MOAC-AMPC), from Python.

A scenario file (TOML) describes a run; ``Simulation`` steps it one control period at a time
(with the GIL released), with numpy views of the true state, of what each controller sees and
of the camera, direct commands or your own Python controller on any robot, snapshots and the
summary. ``run`` is the command line's ``shoal run``. With gymnasium installed, importing shoal
registers ``shoal/PoolFormation-v0`` and ``shoal/Scenario-v0`` (see ``shoal.gym``).

    import shoal
    sim = shoal.Simulation("scenarios/pool_formation.toml", overrides={"sensing.mode": "truth"})
    while not sim.finished:
        sim.step()
    print(sim.summary()["robots"][0]["tracking_rmse_m"])
"""

from importlib.util import find_spec as _find_spec

from ._shoal import (
    ScenarioError,
    Simulation,
    SimulationError,
    Snapshot,
    __version__,
    builtin_scenario,
    builtin_scenarios,
    run,
)
from ._types import CommandLimits, Controller, Observation, State

__all__ = [
    "CommandLimits",
    "Controller",
    "Observation",
    "ScenarioError",
    "Simulation",
    "SimulationError",
    "Snapshot",
    "State",
    "__version__",
    "builtin_scenario",
    "builtin_scenarios",
    "run",
]

if _find_spec("gymnasium") is not None:
    from .gym import register_envs as _register_envs

    _register_envs()
