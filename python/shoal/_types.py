"""The dicts the stepping API returns, as TypedDicts (for editors and mypy; plain dicts at run time)."""

from __future__ import annotations

from typing import Callable, List, Tuple, TypedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

Float64Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class State(TypedDict):
    """Every body's true state (``Simulation.state()``): robots, then obstacles, in scenario order."""

    t_s: float
    """Simulated time, s."""
    ids: List[str]
    """The bodies' ids (n)."""
    is_robot: BoolArray
    """True for a robot, (n,)."""
    position_m: Float64Array
    """Centre positions in the world frame, (n, 3) m."""
    velocity_mps: Float64Array
    """Velocities in the world frame, (n, 3) m/s."""
    yaw_rad: Float64Array
    """Yaw about +z, (n,) rad in (-pi, pi]."""
    yaw_rate_radps: Float64Array
    """Yaw rates, (n,) rad/s."""


class RobotEstimate(TypedDict):
    """A robot's own estimate (ground truth, noisy, or the camera's Kalman filter, by sensing mode)."""

    position_m: Float64Array
    """(3,) m."""
    velocity_mps: Float64Array
    """(3,) m/s."""
    yaw_rad: float
    """rad."""
    yaw_rate_radps: float
    """rad/s."""


class ReferenceHorizon(TypedDict):
    """The reference sampled at t + k*T, k = 0..h."""

    position_m: Float64Array
    """(h + 1, 3) m."""
    velocity_mps: Float64Array
    """(h + 1, 3) m/s."""
    yaw_rad: float
    """rad."""


class Neighbours(TypedDict):
    """The other bodies as the robot's sensing estimates them: the obstacles, then the other robots."""

    ids: tuple[str, ...]
    """Their ids (m)."""
    position_m: Float64Array
    """(m, 3) m."""
    velocity_mps: Float64Array
    """(m, 3) m/s."""
    avoidance_radius_m: Float64Array
    """(m,) m."""
    is_robot: BoolArray
    """(m,)."""


class Observation(TypedDict):
    """What a robot's controller sees at a control step (``Simulation.observation(id)``)."""

    t_s: float
    """Simulated time, s."""
    period_s: float
    """Control period T, s."""
    robot: RobotEstimate
    """Its own estimate."""
    avoidance_radius_m: float
    """Its avoidance radius, m."""
    reference: ReferenceHorizon
    """Its reference over the horizon."""
    neighbours: Neighbours
    """The bodies it must avoid."""
    last_force_n: Float64Array
    """The force commanded at the previous step, (3,) N."""


class CommandLimits(TypedDict):
    """What a robot's actuation produces without saturating (``Simulation.command_limits(id)``)."""

    force_min_n: Float64Array
    """Lower force bound per world axis, (3,) N."""
    force_max_n: Float64Array
    """Upper force bound per world axis, (3,) N."""
    torque_max_nm: float
    """Yaw torque bound (symmetric), N m."""


Controller = Callable[[Observation], Tuple[ArrayLike, float]]
"""A robot's controller: ``controller(observation) -> (force_n, torque_z_nm)``."""
