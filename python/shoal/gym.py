"""shoal scenarios as Gymnasium environments.

Importing ``shoal`` (with gymnasium installed) registers two ids:

- ``shoal/PoolFormation-v0`` -- the main job (``scenarios/pool_formation.toml``: two robots
  crossing the pool past a moving obstacle, wall-reflection currents), with ground-truth
  sensing; ``camera=True`` keeps the scenario's UAV camera in the loop and adds its frames to
  the observation.
- ``shoal/Scenario-v0`` -- any scenario file: ``gymnasium.make("shoal/Scenario-v0",
  scenario="my.toml", overrides={...})``.

Both are ``ShoalEnv``; its keyword arguments are those of ``gymnasium.make``.

**Action** -- a ``Box`` of float32: for each controlled robot (in ``robots`` order) the
world-frame force ``f_x, f_y, f_z`` (N) and yaw torque ``tau_z`` (N m) it commands, bounded by
what its actuation produces without saturating (``Simulation.command_limits``: ``direct``
its force and torque bounds; ``x_jets`` one horizontal bound on both axes, 0.69 N, the
vertical force of the jets tilted by up to ``jet_tilt_max_deg``, 1.18 N, and 0.062 N m for the
main job's jets). Components its actuation cannot produce at all (the vertical force of jets
with ``jet_tilt_max_deg = 0``) are left out: the main job's action is ``f_x, f_y, f_z, tau_z``
per robot, named in ``env.unwrapped.action_names``. It is applied for one control period (0.1 s in the
main job). Actions outside the box are clipped to it; a non-finite one raises
``ValueError``. Robots not controlled keep the scenario's built-in controller.
``gymnasium.wrappers.RescaleAction(env, -1, 1)`` makes it [-1, 1].

**Observation** -- a ``Box`` of float32 (``OBSERVATION_FEATURES`` per controlled robot; the
names are in ``env.unwrapped.observation_names``), what the robot's own sensing gives
(ground truth in ``PoolFormation-v0``; the camera's Kalman filter with ``camera=True``):

- own state: position (3, m), velocity (3, m/s), yaw (rad), yaw rate (rad/s);
- reference error: reference position minus position (3, m), reference velocity minus
  velocity (3, m/s), at the present time;
- the ``neighbours`` nearest bodies it must avoid (obstacles and other robots; default 2),
  nearest first by clearance: relative position (3, m) and velocity (3, m/s), clearance
  (centre distance minus both avoidance radii, m) and a flag 1 (0 and zeros when there are
  fewer bodies).

Every feature is clipped to its bounds in ``OBSERVATION_FEATURES``, far beyond what a run
reaches. With ``camera=True`` the observation is a ``Dict`` of that ``"state"`` and the last
camera frame ``"image"``, ``(H, W, 3)`` uint8.

**Reward** -- per step, over the controlled robots, with ``p`` the true position and ``p_ref``
the reference at the end of the step::

    r = -(tracking_weight * sum |p_ref - p|            (m)
          + effort_weight * sum (|f|^2 + tau_z^2)      (N^2, the applied action)
          + contact_penalty * new contacts)            (robot-robot, robot-obstacle, robot-wall)

with defaults 1, 0.1 and 100.

**Episode end** -- ``terminated`` when a robot touches an obstacle or another robot during
the step (``terminate_on_contact=True``); ``truncated`` when the scenario's duration is
reached (40 s, 400 steps, in the main job), Gymnasium's time-limit rule.

**Seeding** -- ``reset(seed=s)`` runs the scenario under seed ``s`` (currents, obstacle
speeds, sensing noise, camera): one seed gives byte-identical episodes for the same actions.
``reset()`` with no seed draws the next seed from the environment's generator.
"""

from __future__ import annotations

import math
import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, SupportsFloat, Tuple, Union

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from ._shoal import Simulation, builtin_scenario
from ._types import Observation

POOL_FORMATION_ID = "shoal/PoolFormation-v0"
SCENARIO_ID = "shoal/Scenario-v0"

_BIG_M = 100.0
_BIG_MPS = 20.0

OWN_FEATURES: List[Tuple[str, float, float]] = [
    ("position_x_m", -_BIG_M, _BIG_M),
    ("position_y_m", -_BIG_M, _BIG_M),
    ("position_z_m", -_BIG_M, _BIG_M),
    ("velocity_x_mps", -_BIG_MPS, _BIG_MPS),
    ("velocity_y_mps", -_BIG_MPS, _BIG_MPS),
    ("velocity_z_mps", -_BIG_MPS, _BIG_MPS),
    ("yaw_rad", -math.pi, math.pi),
    ("yaw_rate_radps", -50.0, 50.0),
    ("reference_error_x_m", -_BIG_M, _BIG_M),
    ("reference_error_y_m", -_BIG_M, _BIG_M),
    ("reference_error_z_m", -_BIG_M, _BIG_M),
    ("reference_velocity_error_x_mps", -_BIG_MPS, _BIG_MPS),
    ("reference_velocity_error_y_mps", -_BIG_MPS, _BIG_MPS),
    ("reference_velocity_error_z_mps", -_BIG_MPS, _BIG_MPS),
]
"""A controlled robot's own features: (name, low, high)."""

NEIGHBOUR_FEATURES: List[Tuple[str, float, float]] = [
    ("relative_position_x_m", -_BIG_M, _BIG_M),
    ("relative_position_y_m", -_BIG_M, _BIG_M),
    ("relative_position_z_m", -_BIG_M, _BIG_M),
    ("relative_velocity_x_mps", -_BIG_MPS, _BIG_MPS),
    ("relative_velocity_y_mps", -_BIG_MPS, _BIG_MPS),
    ("relative_velocity_z_mps", -_BIG_MPS, _BIG_MPS),
    ("clearance_m", -_BIG_M, _BIG_M),
    ("present", 0.0, 1.0),
]
"""The features of each of the nearest neighbours: (name, low, high)."""

OBSERVATION_FEATURES = (OWN_FEATURES, NEIGHBOUR_FEATURES)
"""Own features, then ``neighbours`` times the neighbour features, per controlled robot."""

_COMMAND_COMPONENTS = ("force_x_n", "force_y_n", "force_z_n", "torque_z_nm")

ObsType = Union[NDArray[np.float32], Dict[str, NDArray[Any]]]
ActType = NDArray[np.float32]


class ShoalEnv(gymnasium.Env[ObsType, ActType]):
    """A shoal scenario as a Gymnasium environment (see the module's documentation).

    Args:
        scenario: a scenario file; or ``None`` with ``scenario_text``.
        scenario_text: scenario TOML (``scenario_file`` names it in messages).
        overrides: ``--set`` overrides, as for ``shoal.Simulation``.
        robots: the robots the agent commands (ids); default all.
        neighbours: how many nearest bodies each robot's observation holds.
        camera: add the camera's frames to the observation (``Dict`` space); the scenario's
            sensing is left as it is.
        tracking_weight, effort_weight, contact_penalty: the reward's weights.
        terminate_on_contact: end the episode at a robot-robot or robot-obstacle contact.
        render_mode: ``None`` or ``"rgb_array"`` (the scenario's camera view, drawn now).
    """

    metadata: Dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: Optional[Union[str, "os.PathLike[str]"]] = None,
        *,
        scenario_text: Optional[str] = None,
        scenario_file: str = "<string>",
        overrides: Optional[Mapping[str, Any]] = None,
        robots: Optional[Sequence[str]] = None,
        neighbours: int = 2,
        camera: bool = False,
        tracking_weight: float = 1.0,
        effort_weight: float = 0.1,
        contact_penalty: float = 100.0,
        terminate_on_contact: bool = True,
        render_mode: Optional[str] = None,
    ) -> None:
        if (scenario is None) == (scenario_text is None):
            raise TypeError("give either a scenario file or scenario_text")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if neighbours < 0:
            raise ValueError(f"neighbours must be >= 0, got {neighbours}")
        if scenario_text is not None:
            self.sim = Simulation.from_toml(scenario_text, scenario_file, overrides)
        else:
            assert scenario is not None
            self.sim = Simulation(scenario, overrides)
        all_robots = self.sim.robot_ids
        self.robots: List[str] = list(all_robots if robots is None else robots)
        unknown = [r for r in self.robots if r not in all_robots]
        if unknown or not self.robots:
            raise ValueError(
                f"robots must name robots of the scenario ({', '.join(all_robots)}), got {self.robots}"
            )
        self._index = [all_robots.index(r) for r in self.robots]
        self.neighbours = neighbours
        self.camera = camera
        self.tracking_weight = tracking_weight
        self.effort_weight = effort_weight
        self.contact_penalty = contact_penalty
        self.terminate_on_contact = terminate_on_contact
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.sim.control_period_s}

        # Each robot's command components its actuation can produce (a bound of zero is
        # dropped: the main job's jets make no vertical force).
        self.action_names: List[str] = []
        self._components: List[Tuple[int, int]] = []  # (robot, component) per action entry
        low: List[float] = []
        high: List[float] = []
        for k, r in enumerate(self.robots):
            limits = self.sim.command_limits(r)
            lows = [*limits["force_min_n"].tolist(), -limits["torque_max_nm"]]
            highs = [*limits["force_max_n"].tolist(), limits["torque_max_nm"]]
            for c, name in enumerate(_COMMAND_COMPONENTS):
                if highs[c] > lows[c]:
                    self.action_names.append(f"{r}/{name}")
                    self._components.append((k, c))
                    low.append(lows[c])
                    high.append(highs[c])
        self.action_space = spaces.Box(
            np.array(low, dtype=np.float32), np.array(high, dtype=np.float32), dtype=np.float32
        )
        self._action_low = np.array(low)
        self._action_high = np.array(high)

        features = OWN_FEATURES + NEIGHBOUR_FEATURES * neighbours
        self.observation_names: List[str] = []
        for r in self.robots:
            self.observation_names += [f"{r}/{name}" for name, _, _ in OWN_FEATURES]
            for k in range(neighbours):
                self.observation_names += [f"{r}/neighbour{k}/{name}" for name, _, _ in NEIGHBOUR_FEATURES]
        self._low = np.array([lo for _, lo, _ in features] * len(self.robots), dtype=np.float32)
        self._high = np.array([hi for _, _, hi in features] * len(self.robots), dtype=np.float32)
        state_space = spaces.Box(self._low, self._high, dtype=np.float32)
        if camera:
            height, width, _ = self.sim.render().shape
            self.observation_space: spaces.Space[Any] = spaces.Dict(
                {
                    "state": state_space,
                    "image": spaces.Box(0, 255, (height, width, 3), dtype=np.uint8),
                }
            )
        else:
            self.observation_space = state_space
        self._contacts = 0
        self._all_contacts = 0

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[ObsType, Dict[str, Any]]:
        """Start an episode: under ``seed`` if given, else under a seed drawn from the
        environment's generator."""
        super().reset(seed=seed)
        scenario_seed = seed if seed is not None else int(self.np_random.integers(0, 2**63))
        self.sim.reset(seed=scenario_seed)
        self._contacts = self.sim.contacts
        self._all_contacts = self._contacts + self.sim.wall_contacts
        return self._observation(first=True), self._info(self._tracking_errors())

    def step(
        self, action: ActType
    ) -> Tuple[ObsType, SupportsFloat, bool, bool, Dict[str, Any]]:
        """Apply ``action`` for one control period."""
        a = np.asarray(action, dtype=np.float64).reshape(self.action_space.shape)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"the action is not finite: {action}")
        a = np.clip(a, self._action_low, self._action_high)
        commands = np.zeros((len(self.robots), 4))
        for value, (k, c) in zip(a, self._components):
            commands[k, c] = value
        for r, command in zip(self.robots, commands):
            self.sim.set_command(r, command[:3], float(command[3]))
        self.sim.step()

        errors = self._tracking_errors()
        contacts = self.sim.contacts
        all_contacts = contacts + self.sim.wall_contacts
        new_contacts = all_contacts - self._all_contacts
        touched = contacts > self._contacts
        self._contacts, self._all_contacts = contacts, all_contacts
        reward = -(
            self.tracking_weight * float(errors.sum())
            + self.effort_weight * float(np.sum(a * a))
            + self.contact_penalty * new_contacts
        )
        terminated = bool(self.terminate_on_contact and touched)
        truncated = bool(self.sim.finished and not terminated)
        return self._observation(), reward, terminated, truncated, self._info(errors)

    def render(self) -> Optional[NDArray[np.uint8]]:
        """The scenario's camera view now (``render_mode="rgb_array"``)."""
        if self.render_mode != "rgb_array":
            return None
        return self.sim.render()

    def _tracking_errors(self) -> NDArray[np.float64]:
        """|p_ref - p| of each controlled robot now (true positions), m."""
        truth = self.sim.state()["position_m"][self._index]
        reference = self.sim.reference_positions()[self._index]
        errors: NDArray[np.float64] = np.linalg.norm(reference - truth, axis=1)
        return errors

    def _info(self, errors: NDArray[np.float64]) -> Dict[str, Any]:
        return {
            "t_s": self.sim.time_s,
            "contacts": self.sim.contacts,
            "wall_contacts": self.sim.wall_contacts,
            "tracking_error_m": errors,
        }

    def _observation(self, first: bool = False) -> ObsType:
        rows = [self._features(self.sim.observation(r, horizon=0)) for r in self.robots]
        state = np.clip(np.concatenate(rows), self._low, self._high).astype(np.float32)
        if not self.camera:
            return state
        image = self.sim.camera_frame()
        if first or image is None:
            image = self.sim.render()
        return {"state": state, "image": image}

    def _features(self, obs: Observation) -> NDArray[np.float64]:
        own = obs["robot"]
        p, v = own["position_m"], own["velocity_mps"]
        ref = obs["reference"]
        out = [
            p,
            v,
            np.array([own["yaw_rad"], own["yaw_rate_radps"]]),
            ref["position_m"][0] - p,
            ref["velocity_mps"][0] - v,
        ]
        n = obs["neighbours"]
        rel_p = n["position_m"] - p
        clearance = (
            np.linalg.norm(rel_p, axis=1) - n["avoidance_radius_m"] - obs["avoidance_radius_m"]
        )
        order = np.argsort(clearance, kind="stable")[: self.neighbours]
        for k in range(self.neighbours):
            if k < len(order):
                j = order[k]
                out += [rel_p[j], n["velocity_mps"][j] - v, np.array([clearance[j], 1.0])]
            else:
                out.append(np.zeros(len(NEIGHBOUR_FEATURES)))
        return np.concatenate(out)


class PoolFormationEnv(ShoalEnv):
    """``shoal/PoolFormation-v0``: the main job's pool (``scenarios/pool_formation.toml``, as
    shipped inside the package), ground-truth sensing unless ``camera=True`` (then the
    scenario's camera loop, and its frames in the observation). Other keyword arguments are
    ``ShoalEnv``'s."""

    def __init__(
        self,
        *,
        camera: bool = False,
        overrides: Optional[Mapping[str, Any]] = None,
        **kwargs: Any,
    ) -> None:
        sensing = {} if camera else {"sensing.mode": "truth"}
        super().__init__(
            scenario_text=builtin_scenario("pool_formation"),
            scenario_file="pool_formation.toml",
            overrides={**sensing, **(overrides or {})},
            camera=camera,
            **kwargs,
        )


def register_envs() -> None:
    """Register ``shoal/PoolFormation-v0`` and ``shoal/Scenario-v0`` (done on ``import shoal``)."""
    registry = gymnasium.envs.registration.registry
    if POOL_FORMATION_ID not in registry:
        gymnasium.register(id=POOL_FORMATION_ID, entry_point="shoal.gym:PoolFormationEnv")
    if SCENARIO_ID not in registry:
        gymnasium.register(id=SCENARIO_ID, entry_point="shoal.gym:ShoalEnv")
