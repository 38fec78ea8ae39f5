"""Pictures of a run: gains per bound, the Q-values of the candidates at each decision, episode returns,
body attitude and apex height. Plain arrays in, PNG files out (matplotlib, Agg), so the same code draws a
recorded graph run (``hopper plot RUN_DIR`` reads the bag) and an in-process one.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hopper_core.control.gains import GAIN_NAMES

GAIN_UNITS = {"k_foot": "s", "kp_att": "1/s", "kd_att": "1"}


@dataclass
class RunData:
    """What a run's pictures need; every time in simulated seconds since the start of the run."""

    bound_time: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (B,) decision times
    bound_episode: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (B,)
    bound_gains: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (B, 3) gains chosen
    episode_returns: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (E,)
    episode_fallen: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (E,)
    decision_time: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (D,)
    decision_values: list[np.ndarray] = field(default_factory=list)  # D arrays (C_d,) of Q-values
    decision_chosen: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (D,) chosen index
    state_time: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (T,)
    roll: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (T,) rad
    pitch: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (T,) rad
    height: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (T,) m, body height


def apex_heights(time: np.ndarray, height: np.ndarray, bound_time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The highest body height between consecutive decisions, and when it was reached."""
    apex_t, apex_z = [], []
    edges = np.r_[bound_time, np.inf] if len(bound_time) else np.array([-np.inf, np.inf])
    for start, end in itertools.pairwise(edges):
        inside = (time >= start) & (time < end)
        if inside.any():
            i = np.flatnonzero(inside)[np.argmax(height[inside])]
            apex_t.append(time[i])
            apex_z.append(height[i])
    return np.array(apex_t), np.array(apex_z)


def plot_run(data: RunData, out_dir: Path, title: str = "") -> list[Path]:
    """Write gains.png, q_values.png, returns.png and attitude.png (those the data allow); returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name: str) -> None:
        fig.tight_layout()
        path = out_dir / name
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)

    if len(data.bound_time):
        fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True)
        for ax, name, column in zip(axes, GAIN_NAMES, data.bound_gains.T, strict=True):
            ax.step(data.bound_time, column, where="post", lw=1.2)
            ax.set_ylabel(f"{name} [{GAIN_UNITS[name]}]")
            for t in _episode_starts(data.bound_time, data.bound_episode):
                ax.axvline(t, color="0.8", lw=0.8, zorder=0)
        axes[0].set_title(f"Gains per bound{title}")
        axes[-1].set_xlabel("run time [s]: simulated, episodes one after another (grey lines: episode starts)")
        save(fig, "gains.png")

    if data.decision_values:
        fig, ax = plt.subplots(figsize=(9, 4))
        for i, (t, values) in enumerate(zip(data.decision_time, data.decision_values, strict=True)):
            ax.scatter(np.full(len(values), t), values, s=2, color="0.7", zorder=1,
                       label="every candidate" if i == 0 else None)
        best = [v.max() for v in data.decision_values]
        chosen = [v[c] for v, c in zip(data.decision_values, data.decision_chosen, strict=True)]
        ax.plot(data.decision_time, best, color="tab:blue", lw=1, label="greedy (max)")
        ax.scatter(data.decision_time, chosen, s=10, color="tab:red", zorder=3, label="chosen")
        ax.set_xlabel("run time [s] (simulated)")
        ax.set_ylabel("Q(s, candidate gains)")
        ax.set_title(f"Q-values of the candidate gains at each decision{title}")
        ax.legend(fontsize=8, loc="lower right")
        save(fig, "q_values.png")

    if len(data.episode_returns):
        fig, ax = plt.subplots(figsize=(9, 3.5))
        episodes = np.arange(len(data.episode_returns))
        ax.plot(episodes, data.episode_returns, marker="o", ms=3, lw=1)
        fell = np.asarray(data.episode_fallen, bool)
        ax.scatter(episodes[fell], data.episode_returns[fell], color="tab:red", marker="x", zorder=3, label="fell")
        ax.set_xlabel("episode")
        ax.set_ylabel("return (max 500)")
        ax.set_title(f"Episode returns{title}")
        if fell.any():
            ax.legend(fontsize=8)
        save(fig, "returns.png")

    if len(data.state_time):
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
        ax1.plot(data.state_time, np.degrees(data.roll), lw=0.8, label="roll")
        ax1.plot(data.state_time, np.degrees(data.pitch), lw=0.8, label="pitch")
        ax1.set_ylabel("body attitude [deg]")
        ax1.legend(fontsize=8)
        ax1.set_title(f"Body attitude and apex height{title}")
        apex_t, apex_z = apex_heights(data.state_time, data.height, data.bound_time)
        ax2.plot(data.state_time, data.height, lw=0.6, color="0.6", label="body height")
        ax2.scatter(apex_t, apex_z, s=12, color="tab:green", zorder=3, label="apex per bound")
        ax2.set_ylabel("height [m]")
        ax2.set_xlabel("run time [s] (simulated)")
        ax2.legend(fontsize=8)
        save(fig, "attitude.png")
    return written


def _episode_starts(time: np.ndarray, episode: np.ndarray) -> np.ndarray:
    change = np.flatnonzero(np.diff(episode) != 0) + 1
    return time[change]
