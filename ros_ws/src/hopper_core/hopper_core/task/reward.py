"""The report's per-step reward.

Every ``REWARD_PERIOD`` (10 ms) of simulated time, while the robot is upright:

    r = 1 - lambda * (roll^2 + pitch^2 + (vx - vx_d)^2 + (vy - vy_d)^2)

with roll and pitch the body attitude in rad, vx and vy the body's horizontal velocity in m/s (world
frame) and lambda = 0.05. The report's text omits the squares on the speeds; its original code squares
them, and so do we. With the default desired velocity (0, 0) this is exactly the original's reward. From
a fall on, r = 0 and the episode ends, so an episode of 500 steps (5 s) totals at most 500. The reward is
not clipped: a very fast or steeply tilted robot earns negative reward until it falls.
"""

from __future__ import annotations

from dataclasses import dataclass

REWARD_LAMBDA = 0.05
REWARD_PERIOD = 0.01  # s of simulated time per reward step
EPISODE_STEPS = 500  # reward steps per episode (5 s)


def step_reward(
    roll: float,
    pitch: float,
    vx: float,
    vy: float,
    desired_velocity: tuple[float, float] = (0.0, 0.0),
    lam: float = REWARD_LAMBDA,
) -> float:
    """Reward of one 10 ms step for an upright robot (angles rad, speeds m/s)."""
    ex = vx - desired_velocity[0]
    ey = vy - desired_velocity[1]
    return 1.0 - lam * (roll * roll + pitch * pitch + ex * ex + ey * ey)


@dataclass(frozen=True)
class TrackingReward:
    """The scenarios' reward, one a user of a speed command cares about: every 10 ms while upright,

        r = 1 - speed_weight |v - v_cmd|^2 - attitude_weight (roll^2 + pitch^2)

    and 0 for every step left after a fall (the episode ends: a fall loses the rest). With weight 1 a 0.3 m/s
    speed error costs 0.09 a step, 45 points over 500 steps, where the report's lambda = 0.05 made it 2.
    """

    speed_weight: float = 1.0  # per (m/s)^2
    attitude_weight: float = 1.0  # per rad^2

    def __post_init__(self) -> None:
        if not (self.speed_weight >= 0 and self.attitude_weight >= 0):
            raise ValueError(f"reward weights must be >= 0, got {self.speed_weight!r}, {self.attitude_weight!r}")

    def step(self, roll: float, pitch: float, speed_error_sq: float) -> float:
        return 1.0 - self.speed_weight * speed_error_sq - self.attitude_weight * (roll * roll + pitch * pitch)
