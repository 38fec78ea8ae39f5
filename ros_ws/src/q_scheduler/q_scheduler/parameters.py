"""The parameters of q_scheduler_node: the policy, its fixed gains or seed, and every learning setting.

Kept apart from the node so that ``hopper launch --set`` and the config check can read them without starting it.
"""

from __future__ import annotations

from typing import Any, Literal, get_args

from hopper_core.control.gains import GAIN_RANGES, HAND_TUNED
from hopper_core.learning.online import ALGORITHMS, LearnerConfig
from hopper_core.learning.qfunction import KERNEL_NORMS, UPDATE_RULES
from hopper_core.learning.retune import RetuneConfig
from hopper_ros import interfaces as hi
from hopper_ros.node_tools import ParamSpec

Policy = Literal["fixed", "random", "learning", "schedule", "retune", "table_bandit"]
POLICIES: tuple[Policy, ...] = get_args(Policy)
D = LearnerConfig()
R = RetuneConfig()
PARAMS = [
    ParamSpec("policy", "fixed", "gain policy: fixed gains, random gains per bound, online learning, a learned "
              "schedule from schedule_file, retune (one gain vector per episode by GP-UCB, for slow change such "
              "as wear), or table_bandit (one mode table per episode by Thompson sampling over bandit_file's tables, "
              "for a told fast context such as a slippery patch ahead)", choices=POLICIES),
    ParamSpec("schedule_file", "", "schedule policy: a learned schedule (.npz written by hopper learn "
              "--save-schedule): tree fitted-Q values over candidate gains, greedy over its baseline"),
    ParamSpec("k_foot", HAND_TUNED.k_foot, "fixed policy: foot placement gain, s", *GAIN_RANGES["k_foot"]),
    ParamSpec("kp_att", HAND_TUNED.kp_att, "fixed policy: stance attitude gain, 1/s", *GAIN_RANGES["kp_att"]),
    ParamSpec("kd_att", HAND_TUNED.kd_att, "fixed policy: stance attitude rate gain", *GAIN_RANGES["kd_att"]),
    ParamSpec("seed", 0, "random policy: seed (episode e draws from (seed, e)); learning: seed of the learner's "
              "generator (warm-up noise, exploration, ties, K-means); table_bandit started from bandit_file: the "
              "Thompson draw after n episodes learned is from (seed, n)", 0, 2**31 - 1),
    ParamSpec("algorithm", D.algorithm, "learning: sarsa (on-policy) or q_learning (off-policy)",
              choices=ALGORITHMS),
    ParamSpec("epsilon", D.epsilon, "learning: exploration rate of the first learning episode", 0.0, 1.0),
    ParamSpec("epsilon_decay", D.epsilon_decay, "learning: epsilon is multiplied by this every episode", 0.0, 1.0),
    ParamSpec("epsilon_min", D.epsilon_min, "learning: floor of epsilon", 0.0, 1.0),
    ParamSpec("alpha", D.alpha, "learning: step size; each Q_i moves alpha * k_i of its gap", 0.0, 1000.0),
    ParamSpec("step_cap", D.step_cap, "learning: largest effective step alpha * max k_i (alpha |k|^2 for "
              "semi_gradient); 0 = no cap", 0.0, 10.0),
    ParamSpec("gamma", D.gamma, "learning: discount per decision (or per 10 ms step with per_step_discount)",
              0.0, 1.0),
    ParamSpec("per_step_discount", D.per_step_discount, "learning: discount gamma^steps instead of gamma per bound"),
    ParamSpec("rule", D.rule, "learning: update rule", choices=UPDATE_RULES),
    ParamSpec("kernel_norm", D.kernel_norm, "learning, fit after warm-up: kernel scaling", choices=KERNEL_NORMS,
              read_only=True),
    ParamSpec("n_kernels", D.n_kernels, "learning, fit after warm-up: number of RBF kernels", 1, 100_000,
              read_only=True),
    ParamSpec("sigma2", D.sigma2, "learning, fit after warm-up: kernel variance (standardised units)", 1e-6, 1e6,
              read_only=True),
    ParamSpec("warmup_bounds", D.warmup_bounds, "learning from scratch: random bounds before the fit "
              "(>= n_kernels)", 1, 1_000_000_000, read_only=True),
    ParamSpec("retune_prior_file", "", "retune: the prior sweep (JSON of hopper adapt: candidates and their "
              "returns on the healthy robot); empty = the hand-tuned gains alone, at retune_prior_return",
              read_only=True),
    ParamSpec("retune_worn_prior_file", "", "retune: a prior sweep of a worn robot (JSON of hopper adapt, "
              "worn_prior_sweep.json), observed when a change of the robot is flagged; empty = none", read_only=True),
    ParamSpec("retune_baseline_file", "", "retune: a start baseline (JSON of hopper adapt, start_baseline.json): "
              "every return, the prior sweeps' too, is learned with its start's predicted share taken out; "
              "empty = raw returns", read_only=True),
    ParamSpec("retune_prior_return", 450.0, "retune without a prior file: the return assumed for the hand-tuned "
              "gains", -1e6, 1e6, read_only=True),
    ParamSpec("retune_beta", R.beta, "retune: width of the upper bound, posterior standard deviations", 0.0, 10.0),
    ParamSpec("retune_memory", R.memory, "retune: episodes after which an observation's noise variance has "
              "doubled (how fast it forgets the robot as it was)", 1e-3, 1e9),
    ParamSpec("retune_change_threshold", R.change_threshold, "retune: standard errors of the hop signature "
              "(hop period, attitude and hip angles at liftoff) that flag a change of the robot; 0 = never",
              0.0, 1e3),
    ParamSpec("retune_forget", R.forget, "retune: how many times noisier what was observed before a flagged "
              "change counts", 1.0, 1e6),
    ParamSpec("retune_prior_offset_sd", R.prior_offset_sd, "retune: prior sd of the prior sweep's level against the "
              "robot's, in 100s of return (0 = the sweep's level as it is; make adapt runs 0.6, with a worn prior "
              "file)", 0.0, 100.0),
    ParamSpec("bandit_file", "", "table_bandit: the mode tables to choose from, with their prior (.npz of "
              "tools/bandit_tables.py, e.g. the shipped ground-bandit.npz); read when there is no checkpoint",
              read_only=True),
    ParamSpec("checkpoint_path", "", "learning: Q-function + learner state file (.npz); retune, table_bandit: "
              "what it has observed (.npz, written after every episode); resumed at start if it "
              "exists; empty = no checkpoints", read_only=True),
    ParamSpec("checkpoint_every_bounds", 500, "learning: write the checkpoint every this many decisions "
              "(0 = only when the node stops)", 0, 1_000_000_000),
    ParamSpec("initial_q_file", "", "learning: start from this Q-function file (.npz) when there is no "
              "checkpoint; empty = warm up from scratch", read_only=True),
]

LIVE_LEARNING = ("algorithm", "epsilon", "epsilon_decay", "epsilon_min", "alpha", "step_cap", "gamma",
                 "per_step_discount", "rule")
"""Learning parameters a running learner takes on at once (the others shape the Q-function, read at start)."""
POLICY_PARAMS: dict[Policy, frozenset[str]] = {
    "fixed": frozenset({"policy", "k_foot", "kp_att", "kd_att"}),
    "random": frozenset({"policy", "seed"}),
    "learning": frozenset({"policy", *LIVE_LEARNING}),
    "schedule": frozenset({"policy", "schedule_file"}),
    "retune": frozenset({"policy", "retune_beta", "retune_memory", "retune_change_threshold", "retune_forget",
                         "retune_prior_offset_sd"}),
    "table_bandit": frozenset({"policy"}),
}
"""Per policy, the parameters whose change remakes (or retunes) it; any other set leaves the policy and its
generator alone, so a random policy's draws stay those of (seed, episode) whatever else is set."""


def learner_config(v: dict[str, Any]) -> LearnerConfig:
    """The learner's configuration from the node's parameter values (raises ValueError if inconsistent)."""
    return LearnerConfig(algorithm=v["algorithm"], alpha=v["alpha"], step_cap=v["step_cap"], gamma=v["gamma"],
                         per_step_discount=v["per_step_discount"], rule=v["rule"], kernel_norm=v["kernel_norm"],
                         n_kernels=v["n_kernels"], sigma2=v["sigma2"], epsilon=v["epsilon"],
                         epsilon_decay=v["epsilon_decay"], epsilon_min=v["epsilon_min"],
                         warmup_bounds=v["warmup_bounds"], seed=v["seed"])


def check(v: dict[str, Any]) -> str | None:
    """Why a whole set of values cannot make a learner (None: it can)."""
    try:
        learner_config(v)
    except ValueError as exc:
        return f"{hi.SCHEDULER_NODE}: {exc}"
    return None
