"""The seam between an episode and whatever moves the robot: what :class:`~hopper_core.task.episode.Episode`
needs of a simulator, as a protocol (as ros2_control keeps controllers apart from hardware).

:class:`~hopper_core.robot.sim.HopperSim` (PyBullet) is the one implementation here; a second simulator, or a
real robot behind a driver, would implement these few methods and run the same episodes, controller and
learners. Importing this module imports no physics engine.
"""

from __future__ import annotations

from typing import Protocol

from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.params import HopperParams
from hopper_core.robot.terrain import Terrain
from hopper_core.robot.types import JointCommand, Observation


class Simulator(Protocol):
    """A robot that an episode can reset, read, command and step, in simulated time."""

    @property
    def params(self) -> HopperParams:
        """The robot as it is simulated now."""

    @property
    def time_ns(self) -> int:
        """Simulated time since the last reset, integer nanoseconds."""

    def use_params(self, params: HopperParams) -> None:
        """Simulate this robot from the next reset on."""

    def use_terrain(self, terrain: Terrain) -> None:
        """Build this terrain from the next reset on."""

    def set_payload(self, kg: float) -> None:
        """Carry this much more mass on the body from now on (until the next reset)."""

    def reset(self, ic: InitialCondition) -> Observation:
        """Put the robot where ``ic`` says and release it; returns the first measured observation."""

    def true_observation(self) -> Observation:
        """The exact state now (for the reward, the falls and the bound bookkeeping)."""

    def observe(self, true: Observation | None = None) -> Observation:
        """What the sensors report now (the true state with any sensor bias)."""

    def command(self, cmd: JointCommand) -> JointCommand:
        """Hold this actuator command from now on; returns what is applied (clipped to the limits)."""

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps."""

    def fallen(self, obs: Observation | None = None) -> bool:
        """Whether the robot has fallen."""

    def push_velocity(self, dvx: float, dvy: float) -> None:
        """Change the robot's horizontal velocity now, m/s in the world frame."""

    def hold_push_force(self, fx: float, fy: float) -> None:
        """Apply a horizontal force on the body from now until changed, N in the world frame."""

    def close(self) -> None:
        """Release the simulator's resources."""
