"""q_scheduler_node: answers every /hopper/bound decision with gains on /hopper/gains.

It asks a hopper_core gain policy for the gains of each bound and publishes them tagged with the bound's
start time (so they are in force from exactly that tick). Policies: ``fixed`` (the hand-tuned gains, or the
``k_foot``/``kp_att``/``kd_att`` parameters), ``random`` per bound, ``learning``: online epsilon-greedy
SARSA / Q-learning (:mod:`hopper_core.learning.online`), one step per bound, learning from the reward of every bound the
simulation reports, with per-episode statistics on /hopper/scheduler/stats; ``schedule`` (a learned schedule file);
and two learners over whole episodes, their returns summed from the bounds' rewards: ``retune`` (GP-UCB over gain
vectors, :mod:`hopper_core.learning.retune`) and ``table_bandit`` (Thompson sampling over mode tables,
:mod:`hopper_core.learning.table_bandit`), each checkpointed after every episode it learns from.

Learning starts, in this order of preference: from ``checkpoint_path`` if that file exists (the same Q_i,
counters and random generator); from ``initial_q_file`` (e.g. a batch-trained Q-function); else from a warm-up
of ``warmup_bounds`` random bounds around the hand-tuned gains. A checkpoint that cannot be read is logged as
one error and **renamed aside** (``<path>.corrupt-<time>``) before anything else happens, so later checkpoints
can be written to the configured path without destroying the bad file, which is kept for inspection.

Checkpoints (atomic: a temporary file, then a rename) are written every ``checkpoint_every_bounds`` decisions
and when the node stops (its ``close()`` runs before :func:`run_node` exits, also after Ctrl-C). Heavy work (the
K-means fit at the end of warm-up, checkpoint writes) runs after the decision's gains are published, while the
simulation runs the bound, so the lockstep simulation does not wait for it at that decision.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from hopper_core.control.gains import Gains
from hopper_core.control.policy import FixedGainsPolicy, GainsPolicy, RandomGainsPolicy
from hopper_core.learning.fqi import GreedyFQIPolicy, load_schedule
from hopper_core.learning.online import EpisodeStats, LearnerDivergedError, OnlineLearner, q_digest
from hopper_core.learning.qfunction import QFileError
from hopper_core.learning.retune import EpisodeRetuner
from hopper_core.learning.table_bandit import ModeTableBandit
from hopper_ros import interfaces as hi
from hopper_ros.node_tools import (
    FatalNodeError,
    RateLimitedLog,
    SubscriptionPoller,
    declare_parameters,
    prefer_sim_time,
    run_node,
    spin_with_poller,
)
from q_scheduler import parameters as p
from q_scheduler.learner_starts import make_learner, make_retuner, make_table_bandit, retune_config


class SchedulerNode(Node):
    def __init__(self) -> None:
        super().__init__(hi.SCHEDULER_NODE)
        prefer_sim_time(self)
        self.values = declare_parameters(self, p.PARAMS, p.check)
        self.log = RateLimitedLog(self.get_logger())
        self.learner: OnlineLearner | None = None
        self.retuner: EpisodeRetuner | None = None
        self.bandit: ModeTableBandit | None = None
        self._episode: int | None = None
        self._bound_ns: int | None = None  # simulated time of the last /hopper/bound message
        self._since_checkpoint = 0
        self._published_stats = 0
        self._diverged = False  # the learner refused an update that would have made Q non-finite: save nothing more
        self._make_policy()
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.gains_pub = self.create_publisher(Float64MultiArray, hi.GAINS_TOPIC, hi.GAINS_QOS)
        self.stats_pub = self.create_publisher(Float64MultiArray, hi.SCHEDULER_STATS_TOPIC, hi.SCHEDULER_STATS_QOS)
        self.q_values_pub = self.create_publisher(Float64MultiArray, hi.Q_VALUES_TOPIC, hi.Q_VALUES_QOS)
        # the bounds on their own wait set: the executor would also wake for every /clock message (1 kHz or
        # more in lockstep), taking CPU from the simulation and the controller on a small machine
        self.poller = SubscriptionPoller(self, [
            self.create_subscription(Float64MultiArray, hi.BOUND_TOPIC, self._on_bound, hi.BOUND_QOS)])
        self.get_logger().info(f"ready; policy {self.policy}; waiting for /hopper/bound")

    # --- policies ---
    def _make_policy(self) -> None:
        v = self.values
        if v["policy"] == "learning":
            if self.learner is None:
                self.learner = make_learner(v, self.checkpoint_path, self.get_logger().info,
                                            self.get_logger().error)
            else:  # a running learner keeps its Q_i and counters; only the live settings change
                live = {name: v[name] for name in p.LIVE_LEARNING}
                self.learner.config = dataclasses.replace(self.learner.config, **live)
                if self.policy is not self.learner and self._episode is not None:
                    # back from another policy, whose bounds the learner did not see: the rest of this episode
                    # counts as an episode of its own, and the open bound is dropped unlearned
                    self.learner.begin_episode(self._episode)
            self.policy: GainsPolicy = self.learner
        elif v["policy"] == "random":
            self.policy = RandomGainsPolicy(seed=v["seed"])
            if self._episode is not None:  # made mid-episode: draw from (seed, episode), as from its start
                self.policy.begin_episode(self._episode)
        elif v["policy"] == "retune":
            if self.retuner is None:
                self.retuner = make_retuner(v, self.checkpoint_path, self.get_logger().info, self.get_logger().error)
            elif self.policy is not self.retuner and self._episode is not None:
                self.retuner.abandon_episode()  # back in mid-episode: another policy played its start
            self.retuner.reconfigure(retune_config(v, self.retuner.config))
            self.policy = self.retuner
        elif v["policy"] == "table_bandit":
            if self.bandit is None:  # made mid-episode, it learns from the next episode on
                self.bandit = make_table_bandit(v, self.checkpoint_path, self.get_logger().info,
                                                self.get_logger().error)
            elif self.policy is not self.bandit and self._episode is not None:
                self.bandit.abandon_episode()  # back in mid-episode: another policy played its start
            self.policy = self.bandit
        elif v["policy"] == "schedule":
            if not v["schedule_file"]:
                raise ValueError(f"{hi.SCHEDULER_NODE}: policy schedule needs schedule_file (a .npz of hopper learn)")
            self.policy = load_schedule(Path(v["schedule_file"]).expanduser())  # QFileError names the problem
        else:
            self.policy = FixedGainsPolicy(Gains(v["k_foot"], v["kp_att"], v["kd_att"]))

    def _on_parameters_set(self, params: list[Parameter]) -> None:
        if not {q.name for q in params} & p.POLICY_PARAMS[self.values["policy"]]:
            return
        previous = self.policy
        try:
            self._make_policy()
        except ValueError as exc:  # e.g. policy:=learning with an unreadable initial_q_file
            self.policy = previous
            self.get_logger().error(f"cannot switch to the {self.values['policy']} policy: {exc}; keeping {previous}")

    @property
    def checkpoint_path(self) -> Path | None:
        return Path(self.values["checkpoint_path"]).expanduser() if self.values["checkpoint_path"] else None

    # --- messages ---
    def _on_bound(self, msg: Float64MultiArray) -> None:
        try:
            bound = hi.BoundMessage.from_msg(msg)
        except ValueError as exc:
            self.log.warn("bad bound", f"ignored a /hopper/bound message: {exc}")
            return
        # a new episode: a new number, or simulated time going back under the same number (a restarted
        # simulation counts its episodes from 0 again); an open bound of the previous one is dropped unlearned
        went_back = self._bound_ns is not None and bound.time_ns < self._bound_ns
        if bound.episode != self._episode or went_back:
            self._episode = bound.episode
            self.policy.begin_episode(bound.episode)
        self._bound_ns = bound.time_ns
        if self.policy is self.retuner:
            flagged = len(self.retuner.changes)
            if self.retuner.take_bound(bound.bound, bound.reward, bound.done, bound.time_ns, bound.state):
                if len(self.retuner.changes) > flagged:
                    self.get_logger().info(f"the robot hops differently since the retuner's episode "
                                           f"{self.retuner.changes[-1]}: retuning (next gains {self.retuner.gains})")
                self._checkpoint()  # an episode learned (the next begins with the choice made here)
        if self.policy is self.bandit and self.bandit.take_bound(bound.bound, bound.reward, bound.done):
            self._checkpoint()  # an episode learned (its next table is drawn at the next episode's first bound)
        if self.policy is self.learner and self.learner is not None:
            try:
                self._learn(self.learner, bound)
            except LearnerDivergedError as exc:  # the update was not applied; nothing after it is saved
                self._diverged = True
                path = self.checkpoint_path
                kept = f"the last checkpoint {path} is kept, nothing after it saved" if path else "nothing saved"
                raise FatalNodeError(f"{hi.SCHEDULER_NODE}: {exc}; stopping, {kept}") from None
            return
        if bound.done:
            return
        gains = self.policy.choose_ahead(bound.state, bound.bound, bound.command, bound.ahead)
        self.gains_pub.publish(hi.gains_to_msg(gains, bound.time_ns))
        if isinstance(self.policy, GreedyFQIPolicy | EpisodeRetuner | ModeTableBandit) \
                and self.policy.last_values is not None:
            self.q_values_pub.publish(hi.q_values_to_msg(self.policy.candidate_array, self.policy.last_values,
                                                         self.policy.last_index, bound.time_ns))

    def _learn(self, learner: OnlineLearner, bound: hi.BoundMessage) -> None:
        """One message for the learner: what the closed bound earned, then (at a decision) the next gains."""
        closed = bound.gains.as_array()
        if bound.done:
            learner.observe_bound(bound.reward, bound.steps, closed, bound.fallen, complete=False)
        else:
            if bound.bound > 0:
                learner.observe_bound(bound.reward, bound.steps, closed, fallen=False, complete=True)
            gains = learner.decide(bound.state, bound.bound)
            self.gains_pub.publish(hi.gains_to_msg(gains, bound.time_ns))
            # the rest runs while the simulation plays the bound
            if learner.last_values is not None and learner.q is not None:
                self.q_values_pub.publish(hi.q_values_to_msg(learner.q.candidates, learner.last_values,
                                                             learner.last_index, bound.time_ns))
            if learner.fit_due:
                start = time.perf_counter()
                q = learner.fit_warmup()
                self.get_logger().info(
                    f"warm-up over: fitted {q.n_kernels} kernels and {len(q.candidates)} candidate gains, replayed "
                    f"the warm-up once (mean |TD error| {learner.replay_mean_abs_td_error:.2f}) in "
                    f"{time.perf_counter() - start:.2f} s; acting epsilon-greedily from the next bound")
            self._since_checkpoint += 1
            every = self.values["checkpoint_every_bounds"]
            if every and self._since_checkpoint >= every:
                self._checkpoint()
        self._publish_stats(learner)

    def _publish_stats(self, learner: OnlineLearner) -> None:
        for stats in learner.history[self._published_stats:]:
            self.stats_pub.publish(_stats_message(stats).to_msg())
            td = f"mean |TD error| {stats.mean_abs_td_error:.2f} over {stats.updates} updates" if stats.updates \
                else "no updates"
            self.get_logger().info(
                f"episode {stats.episode}: return {stats.total_reward:.2f}{' (fell)' if stats.fallen else ''}, "
                f"{stats.bounds} bounds, epsilon {stats.epsilon:.3f}, {td}, {stats.total_updates} in all"
                + (" (warming up)" if stats.warming_up else ""))
        self._published_stats = len(learner.history)

    def _checkpoint(self) -> Path | None:
        """Write the checkpoint if there is a path and a Q-function; a failure is logged, not fatal."""
        self._since_checkpoint = 0
        path = self.checkpoint_path
        episodic = self._episodic
        state = episodic or self.learner
        if path is None or state is None:
            return None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            return state.save(path) if state is episodic else self.learner.save_checkpoint(path)
        except (OSError, QFileError) as exc:  # QFileError: a Q-function save() refuses (non-finite values)
            self.log.warn("checkpoint", f"could not write the checkpoint {path}: {exc}")
            return None

    @property
    def _episodic(self) -> EpisodeRetuner | ModeTableBandit | None:
        """The learner over whole episodes in use, if one is (it saves itself; the online learner does not)."""
        return self.policy if self.policy is self.retuner or self.policy is self.bandit else None

    def close(self) -> None:
        """Save the learner on the way out (run_node calls this before it exits, Ctrl-C included)."""
        if (episodic := self._episodic) is not None and self.checkpoint_path is not None:
            written = self._checkpoint()  # an episode still open is not learned: it was not played to its end
            name = "retuner" if episodic is self.retuner else "table bandit"
            print(f"[INFO] [{hi.SCHEDULER_NODE}]: saved the {name} to {written} ({episodic.episodes} episodes)"
                  if written else f"[WARN] [{hi.SCHEDULER_NODE}]: the {name} was not saved", file=sys.stderr,
                  flush=True)
            return
        if self.learner is None or self.checkpoint_path is None or self._diverged:
            return
        written = self._checkpoint()
        text = (f"saved checkpoint {written} (episodes_seen {self.learner.episodes_seen}, updates "
                f"{self.learner.total_updates}, Q_i digest {q_digest(self.learner.q)})" if written and self.learner.q
                else "still warming up: no checkpoint written")
        if rclpy.ok():
            self.get_logger().info(text)
        else:  # after Ctrl-C rclpy's logging is already finalised
            print(f"[INFO] [{hi.SCHEDULER_NODE}]: {text}", file=sys.stderr, flush=True)


def _stats_message(s: EpisodeStats) -> hi.SchedulerStatsMessage:
    return hi.SchedulerStatsMessage(
        episode=s.episode, episodes_seen=s.episodes_seen, total_reward=s.total_reward, fallen=s.fallen,
        bounds=s.bounds, epsilon=s.epsilon, mean_abs_td_error=s.mean_abs_td_error, bounds_learned=s.updates,
        total_bounds_learned=s.total_updates, warming_up=s.warming_up)


def main(args: list[str] | None = None) -> int:
    return run_node(SchedulerNode, args, spin=lambda node, executor: spin_with_poller(node, executor, node.poller))


if __name__ == "__main__":
    raise SystemExit(main())
