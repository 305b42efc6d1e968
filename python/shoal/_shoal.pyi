"""Type stubs of the extension module ``shoal._shoal`` (Rust, pyo3); ``shoal`` re-exports it."""

import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union, final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._types import CommandLimits, Controller, Observation, State

__all__ = [
    "ScenarioError",
    "Simulation",
    "SimulationError",
    "Snapshot",
    "__version__",
    "builtin_scenario",
    "builtin_scenarios",
    "run",
]

__version__: str

_Path = Union[str, "os.PathLike[str]"]
_OverrideValue = Union[str, int, float, bool, Sequence[Any], Mapping[str, Any], np.generic, NDArray[Any]]

class ScenarioError(ValueError):
    """A scenario file or override that is not valid; the message is the CLI's, located as
    ``file:line:col: field: what was expected``."""

class SimulationError(RuntimeError):
    """A simulation that cannot go on: it is finished, an earlier step failed, or its camera
    could not draw."""

@final
class Snapshot:
    """A copy of a simulation's whole state, taken by ``Simulation.snapshot()``."""

    @property
    def time_s(self) -> float:
        """Simulated time of the snapshot, s."""

@final
class Simulation:
    """A run in progress, stepped one control period at a time (the GIL is released while it
    steps, so Python threads may step several simulations at once).

    ``path`` is a scenario file; ``overrides`` a dict of ``--set`` paths to values (a string
    as on the command line, or a number, boolean, sequence or dict written as TOML);
    ``seed`` replaces the scenario's seed. A bad file or override raises ``ScenarioError``.
    """

    def __new__(
        cls,
        path: _Path,
        overrides: Optional[Mapping[str, _OverrideValue]] = None,
        seed: Optional[int] = None,
    ) -> "Simulation": ...
    @staticmethod
    def from_toml(
        text: str,
        file: Optional[str] = None,
        overrides: Optional[Mapping[str, _OverrideValue]] = None,
        seed: Optional[int] = None,
    ) -> "Simulation":
        """A simulation of scenario TOML ``text`` (``file`` names it in error messages,
        ``<string>`` by default)."""
    def step(self, n: int = 1) -> int:
        """Advance ``n`` control periods (fewer if the run finishes first); returns how many
        were taken. Raises ``SimulationError`` if the run is already finished or failed, and a
        Python controller's own exception if it raised (the run is then failed)."""
    @property
    def finished(self) -> bool:
        """True once the scenario's duration has been simulated."""
    @property
    def time_s(self) -> float:
        """Simulated time, s."""
    @property
    def control_steps(self) -> int:
        """Control steps taken so far."""
    @property
    def control_period_s(self) -> float:
        """Control period T, s."""
    @property
    def duration_s(self) -> float:
        """The scenario's duration, s."""
    @property
    def seed(self) -> int:
        """The scenario's seed."""
    @property
    def name(self) -> str:
        """The scenario's name."""
    @property
    def robot_ids(self) -> List[str]:
        """The robots' ids, in scenario order."""
    @property
    def obstacle_ids(self) -> List[str]:
        """The obstacles' ids, in scenario order."""
    @property
    def contacts(self) -> int:
        """Physical contacts so far of robot-robot and robot-obstacle pairs."""
    @property
    def wall_contacts(self) -> int:
        """Robot-wall contacts so far."""
    @property
    def frame_source(self) -> Optional[str]:
        """What draws the camera frames (``wgpu: <adapter>``, ``raycast (CPU)``), if anything."""
    def state(self) -> State:
        """Every body's true state now, robots then obstacles."""
    def observation(self, robot_id: str, horizon: Optional[int] = None) -> Observation:
        """What robot ``robot_id``'s controller sees at the next step (``horizon`` reference
        steps beyond the present one; by default what its controller asks for). An unknown id
        raises ``ValueError``."""
    def camera_frame(self) -> Optional[NDArray[np.uint8]]:
        """The last camera frame the run drew, (H, W, 3) uint8, or None (no camera, or none yet)."""
    def render(self) -> NDArray[np.uint8]:
        """The scene as the scenario's camera sees it now, (H, W, 3) uint8, drawn without
        stepping or changing the run."""
    def film(self, every: int = 1) -> None:
        """Draw every ``every``-th camera frame even when sensing is not the camera."""
    def set_command(self, robot_id: str, force_n: ArrayLike, torque_z_nm: float = 0.0) -> None:
        """Drive robot ``robot_id`` by a world-frame force (N, shape (3,)) and yaw torque (N m)
        from the next step on, until changed. A wrong shape or a non-finite value raises
        ``ValueError`` and nothing reaches the physics."""
    def set_controller(
        self, robot_id: str, controller: Optional[Controller], horizon: int = 0
    ) -> None:
        """Put ``controller(observation) -> (force_n, torque_z_nm)`` on robot ``robot_id`` from
        the next step on (``horizon`` reference steps beyond the present one); ``None`` puts the
        built-in controller back. Its exceptions come out of ``step``."""
    def command_limits(self, robot_id: str) -> CommandLimits:
        """The force and torque bounds robot ``robot_id``'s actuation produces without saturating."""
    def reference_positions(self) -> NDArray[np.float64]:
        """Each robot's reference position now, (robots, 3) m."""
    def snapshot(self) -> Snapshot:
        """A copy of the whole run; ``restore`` it into any simulation of the same scenario."""
    def restore(self, snapshot: Snapshot) -> None:
        """Go back (or forward) to ``snapshot``; it steps on to the same bytes."""
    def reset(self, seed: Optional[int] = None) -> None:
        """Start again at t = 0 with the built-in controllers; with ``seed``, under that seed."""
    def summary(self) -> Dict[str, Any]:
        """The summary so far, as ``summary.json`` holds it."""

def run(
    path: _Path,
    out: Optional[_Path] = None,
    overrides: Optional[Mapping[str, _OverrideValue]] = None,
    seed: Optional[int] = None,
    *,
    plots: bool = True,
    frames_every: Optional[int] = None,
) -> Dict[str, Any]:
    """Run scenario ``path`` into folder ``out`` (default ``runs/<name>/``) as ``shoal run``
    does, and return its summary."""

def builtin_scenarios() -> List[str]:
    """The names of the scenario files shipped with shoal."""

def builtin_scenario(name: str) -> str:
    """The TOML text of the shipped scenario ``name`` (e.g. ``"pool_formation"``)."""
