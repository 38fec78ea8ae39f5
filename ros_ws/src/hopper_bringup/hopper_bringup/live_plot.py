"""``hopper launch --plot``: a window that shows the gains and the Q-values changing as the hopper hops.

It listens to /hopper/bound, /hopper/scheduler/q_values, /hopper/scheduler/stats and /hopper/odom from
the launcher's process and redraws twice a second: the gains of every bound, the Q-values of all candidate
gains at the latest decision (the chosen one marked), and the episode returns. It needs a display; where
there is none it says so before anything starts (``hopper plot RUN_DIR`` draws the same pictures as files).
"""

from __future__ import annotations

import contextlib
import time

import numpy as np
import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from hopper_bringup.run_data import RunCollector
from hopper_core.control.gains import GAIN_NAMES
from hopper_core.robot.display import display_problem
from hopper_core.robot.types import quaternion_to_rpy
from hopper_ros import interfaces as hi

REDRAW_S = 0.5


def require_display() -> None:
    """Fail with one clear line where no window can open (before the graph starts)."""
    if problem := display_problem("--plot", "record the run with --record and draw it with `hopper plot RUN_DIR`"):
        raise RuntimeError(problem)


class LivePlot:
    """Subscriptions and a matplotlib window; call :meth:`step` often (it never blocks for long)."""

    def __init__(self) -> None:
        require_display()
        import matplotlib

        matplotlib.use("TkAgg")
        import matplotlib.pyplot as plt

        self.plt = plt
        if not rclpy.ok():
            rclpy.init()
        self.node = Node("hopper_live_plot", start_parameter_services=False)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.collector = RunCollector()
        self.last_table: np.ndarray | None = None
        n = self.node
        n.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, self._on_bound, hi.BOUND_QOS)
        n.create_subscription(Float64MultiArray, hi.Q_VALUES_TOPIC, self._on_q_values, hi.Q_VALUES_QOS)
        n.create_subscription(Odometry, hi.ODOM_TOPIC, self._on_odom, hi.STATE_QOS)
        self.fig = plt.figure(figsize=(11, 6))
        grid = self.fig.add_gridspec(3, 2)
        self.gain_axes = [self.fig.add_subplot(grid[i, 0]) for i in range(3)]
        self.q_axis = self.fig.add_subplot(grid[0:2, 1])
        self.return_axis = self.fig.add_subplot(grid[2, 1])
        self.fig.canvas.manager.set_window_title("hopper: gains and Q-values")
        plt.show(block=False)
        self._drawn_at = 0.0
        self.closed = False
        self.fig.canvas.mpl_connect("close_event", lambda _event: setattr(self, "closed", True))

    # --- messages ---
    def _on_bound(self, msg: Float64MultiArray) -> None:
        with contextlib.suppress(ValueError):  # a bad message is the sim's problem, not the picture's
            self.collector.add_bound(hi.BoundMessage.from_msg(msg))

    def _on_q_values(self, msg: Float64MultiArray) -> None:
        try:
            stamp, table = hi.msg_to_q_values(msg)
        except ValueError:
            return
        self.collector.add_q_values(stamp, table)
        self.last_table = table

    def _on_odom(self, msg: Odometry) -> None:
        o = msg.pose.pose.orientation
        roll, pitch, _ = quaternion_to_rpy(np.array([o.x, o.y, o.z, o.w]))
        self.collector.add_state(hi.ns_of(msg.header.stamp), roll, pitch, msg.pose.pose.position.z)

    # --- drawing ---
    def step(self) -> bool:
        """Take what arrived, redraw if due, serve the window; True once the window was closed."""
        deadline = time.monotonic() + 0.02
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)
        if time.monotonic() - self._drawn_at >= REDRAW_S:
            self._drawn_at = time.monotonic()
            self.redraw()
        self.plt.pause(0.001)
        return self.closed

    def redraw(self) -> None:
        d = self.collector.data()
        for ax, name, column in zip(self.gain_axes, GAIN_NAMES, d.bound_gains.T, strict=False):
            ax.clear()
            ax.step(d.bound_time, column, where="post")
            ax.set_ylabel(name)
        self.gain_axes[0].set_title("gains per bound")
        self.gain_axes[-1].set_xlabel("run time [s]")
        self.q_axis.clear()
        if self.last_table is not None:
            t = self.last_table
            order = np.argsort(t[:, 1])  # candidates sorted by kp_att, the gain that matters most here
            self.q_axis.bar(np.arange(len(t)), t[order, 3], color=np.where(t[order, 4] > 0, "tab:red", "0.6"))
            low, high = t[:, 3].min(), t[:, 3].max()
            margin = max(0.1 * (high - low), 1e-6)  # Q-values differ by little: show the differences
            self.q_axis.set_ylim(low - margin, high + margin)
            self.q_axis.set_xlabel("candidate gains (sorted by kp_att); red: chosen")
        self.q_axis.set_title("Q-values at the latest decision")
        self.return_axis.clear()
        self.return_axis.plot(d.episode_returns, marker="o", ms=3)
        self.return_axis.set_xlabel("episode")
        self.return_axis.set_ylabel("return")
        self.fig.tight_layout()
        self.fig.canvas.draw_idle()

    def close(self) -> None:
        self.plt.close(self.fig)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()
