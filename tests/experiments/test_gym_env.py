"""The gymnasium environment: API conformance, same physics as run_episode, determinism, stock machinery."""

from __future__ import annotations

import importlib.util
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import RecordEpisodeStatistics, RescaleAction

from hopper_core.control.gains import HAND_TUNED, Gains, gain_bounds
from hopper_core.control.policy import FixedGainsPolicy
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.task.episode import run_episode
from hopper_experiments import gym_env
from hopper_experiments.gym_env import DEFAULT_CANDIDATES, ENV_ID, HopperGainEnv

# A release the hand-tuned gains hop through for 5 s, and that the clipped extreme action drops in ~0.5 s.
THROWN = InitialCondition(roll=0.1, pitch=-0.15, drop_height=0.2, vx=0.4, vy=-0.3)

# check_env's advice that action_type="box" does not take, on purpose: its Box is the gains' physical range (the
# default, "normalized", is the [-1, 1] the checker asks for)
KNOWN_ADVICE = {"box": (".*For Box action spaces, we recommend",), "normalized": (), "discrete": ()}


@pytest.fixture
def env():
    e = HopperGainEnv()
    yield e
    e.close()


def run(env: gymnasium.Env, actions, **reset_kwargs):
    """One whole episode; ``actions(i)`` gives the i-th action. Returns observations, rewards, the last step."""
    obs, reset_info = env.reset(**reset_kwargs)
    observations, rewards = [obs], []
    while True:
        obs, reward, terminated, truncated, info = env.step(actions(len(rewards)))
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            return np.array(observations), np.array(rewards), (terminated, truncated, info | {"reset": reset_info})


@pytest.mark.parametrize("action_type", ["normalized", "box", "discrete"])
@pytest.mark.parametrize("scenario", [None, "push"])
def test_check_env_passes(action_type, scenario):
    e = gymnasium.make(ENV_ID, action_type=action_type, scenario=scenario)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # any other warning of the checker fails the test
            for advice in KNOWN_ADVICE[action_type]:
                warnings.filterwarnings("ignore", message=advice)
            check_env(e.unwrapped)  # with a spec: also checks make-from-spec and a double close
    finally:
        e.close()


@pytest.mark.parametrize(("action_type", "action"), [("box", HAND_TUNED.as_array()), ("discrete", 0)])
def test_hand_tuned_episode_is_run_episode(action_type, action):
    """Fixed hand-tuned gains score what run_episode scores from the same release: the env drives the same physics."""
    env = HopperGainEnv(action_type=action_type)
    try:
        observations, rewards, (terminated, truncated, info) = run(env, lambda i: action, seed=5)
    finally:
        env.close()
    expected = run_episode(info["reset"]["initial_condition"], FixedGainsPolicy(HAND_TUNED))
    assert rewards.sum() == pytest.approx(expected.total_reward, abs=1e-9)
    assert len(rewards) == len(expected.bounds)
    np.testing.assert_allclose(rewards, [b.reward for b in expected.bounds], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(observations[:-1], [b.state for b in expected.bounds])
    assert (terminated, truncated) == (expected.fallen, not expected.fallen)
    assert info["steps"] == expected.steps and info["bound"] == len(expected.bounds) - 1
    np.testing.assert_array_equal(info["gains"], HAND_TUNED.as_array())


def test_same_seed_same_episode():
    def random_episode(seed: int):
        env = HopperGainEnv()
        try:
            env.action_space.seed(seed)
            first = run(env, lambda i: env.action_space.sample(), seed=seed)
            second = run(env, lambda i: env.action_space.sample())  # unseeded reset: continues the seeded stream
            return first, second
        finally:
            env.close()

    (obs_a, rew_a, _), (obs_a2, rew_a2, _) = random_episode(3)
    (obs_b, rew_b, _), (obs_b2, rew_b2, _) = random_episode(3)
    np.testing.assert_array_equal(obs_a, obs_b)  # bit for bit
    np.testing.assert_array_equal(rew_a, rew_b)
    np.testing.assert_array_equal(obs_a2, obs_b2)
    np.testing.assert_array_equal(rew_a2, rew_b2)
    assert not np.array_equal(obs_a[0], obs_a2[0])  # a new episode, a new release


def test_forced_initial_condition(env):
    obs, info = env.reset(options={"initial_condition": THROWN})
    assert info["initial_condition"] == THROWN
    np.testing.assert_allclose(obs[:2], [THROWN.vx, THROWN.vy])  # released with the forced speed
    assert obs.dtype == np.float64 and obs in env.observation_space
    with pytest.raises(TypeError):
        env.reset(options={"initial_condition": (0.1, 0.2)})


def test_bad_action_falls_and_is_clipped(env):
    """An out-of-range action is clipped (here to k_foot max, no attitude servo), and that gain set falls."""
    _, rewards, (terminated, truncated, info) = run(
        env, lambda i: np.array([5.0, -10.0, -1.0]), options={"initial_condition": THROWN}
    )
    assert terminated and not truncated and info["fallen"]
    np.testing.assert_array_equal(info["gains"], [0.5, 0.0, 0.0])
    assert info["steps"] < 100 and info["time"] < 1.0
    expected = run_episode(THROWN, FixedGainsPolicy(Gains(0.5, 0.0, 0.0)))
    assert expected.fallen and rewards.sum() == pytest.approx(expected.total_reward, abs=1e-9)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(HAND_TUNED.as_array())  # the episode is over
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 30.0, 0.1]))  # non-finite actions are rejected, not clipped


def test_discrete_candidates():
    low, high = gain_bounds()
    assert np.array_equal(np.clip(DEFAULT_CANDIDATES, low, high), DEFAULT_CANDIDATES)  # all in the safe ranges
    np.testing.assert_array_equal(DEFAULT_CANDIDATES[0], HAND_TUNED.as_array())
    env = HopperGainEnv(action_type="discrete", candidates=np.array([[0.08, 30.0, 0.1], [0.5, 0.0, 0.0]]))
    try:
        assert env.action_space == gymnasium.spaces.Discrete(2)
        env.reset(options={"initial_condition": THROWN})
        np.testing.assert_array_equal(env.step(1)[4]["gains"], [0.5, 0.0, 0.0])
    finally:
        env.close()
    with pytest.raises(ValueError, match="safe range"):
        HopperGainEnv(action_type="discrete", candidates=np.array([[0.08, 300.0, 0.1]]))
    with pytest.raises(ValueError, match="shape"):
        HopperGainEnv(action_type="discrete", candidates=np.zeros((2, 2)))


def test_registration_survives_a_second_import():
    spec = importlib.util.spec_from_file_location("hopper_core_gym_env_again", gym_env.__file__)
    module = importlib.util.module_from_spec(spec)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gymnasium warns "Overriding environment" on a re-registration
        spec.loader.exec_module(module)
    assert gymnasium.spec(ENV_ID).entry_point == "hopper_experiments.gym_env:HopperGainEnv"
    env = gymnasium.make("hopper_experiments.gym_env:HopperGain-v0")  # the module:id form imports the module itself
    assert isinstance(env.unwrapped, HopperGainEnv)
    env.close()
    env.close()  # closing twice is allowed


def test_stock_wrappers_random_agent():
    """gymnasium.make + RescaleAction + RecordEpisodeStatistics, driven by a random agent for a whole episode."""
    env = RecordEpisodeStatistics(RescaleAction(gymnasium.make(ENV_ID), -1.0, 1.0))
    try:
        env.action_space.seed(1)
        assert env.action_space.low.tolist() == [-1.0] * 3
        _, rewards, (terminated, truncated, info) = run(env, lambda i: env.action_space.sample(), seed=1)
    finally:
        env.close()
    assert (terminated, truncated) == (info["fallen"], not info["fallen"])  # a fall ends it, else the 500th step
    assert info["episode"]["r"] == pytest.approx(rewards.sum()) and info["episode"]["l"] == len(rewards)
    low, high = gain_bounds()
    env.action_space.seed(1)  # the same draws again: the last one, rescaled from [-1, 1], is the gains in force
    last = [env.action_space.sample() for _ in range(len(rewards))][-1]
    assert info["gains"] == pytest.approx(low + (last + 1.0) / 2.0 * (high - low))


def test_vector_env_random_agent():
    """A SyncVectorEnv of two discrete envs, random agent, through at least one autoreset."""
    envs = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(ENV_ID, action_type="discrete")] * 2)
    envs = gymnasium.wrappers.vector.RecordEpisodeStatistics(envs)
    try:
        obs, _ = envs.reset(seed=0)
        envs.action_space.seed(0)
        assert obs.shape == (2, 6) and obs.dtype == np.float64
        finished: list[float] = []
        ends = 0
        for _ in range(30):
            obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
            assert obs.shape == (2, 6) and np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))
            ends += int(np.sum(terminated | truncated))
            if "episode" in infos:
                finished += infos["episode"]["r"][infos["_episode"]].tolist()
    finally:
        envs.close()
    assert finished and len(finished) == ends, "no episode ended in 30 bounds"
    assert all(-100.0 < r <= 500.0 for r in finished)


def test_a_scenario_episode_in_the_env_is_the_in_process_one_with_the_operating_point_observed():
    from hopper_core.task.scenarios import SCENARIOS

    scenario = SCENARIOS["speed"]
    env = HopperGainEnv(action_type="box", scenario="speed")
    try:
        assert env.observation_space.shape == (8,)
        observations, rewards, (_terminated, _truncated, info) = run(
            env, lambda i: HAND_TUNED.as_array(), options={"split": "heldout", "episode": 4})
        ic, config = scenario.episode("heldout", 4)
        expected = run_episode(ic, FixedGainsPolicy(HAND_TUNED), config)
        assert rewards.sum() == pytest.approx(expected.total_reward, abs=1e-9)
        assert info["steps"] == expected.steps == (scenario.steps if not expected.fallen else info["steps"])
        np.testing.assert_array_equal(observations[:-1, :6], [b.state for b in expected.bounds])
        times = [b.start_time for b in expected.bounds]
        np.testing.assert_array_equal(observations[:-1, 6:], [config.command.at(t) for t in times])
        assert len({tuple(o) for o in observations[:, 6:]}) > 2  # the command changes within the episode
        first, _ = env.reset(seed=3)  # a random training episode, drawn from the seed
        again, _ = env.reset(seed=3)
        np.testing.assert_array_equal(first, again)
    finally:
        env.close()
    with pytest.raises(ValueError, match="not both"):
        HopperGainEnv(scenario="speed", config=config)
    with pytest.raises(ValueError, match="unknown scenario 'sped'"):
        HopperGainEnv(scenario="sped")


def test_the_normalized_action_spans_the_safe_ranges_and_scores_as_the_gains_it_stands_for():
    low, high = gain_bounds()
    env = HopperGainEnv()
    try:
        assert env.action_space.low.tolist() == [-1.0] * 3 and env.action_space.high.tolist() == [1.0] * 3
        assert env.gains_for(np.array([-1.0, -1.0, -1.0])).as_array().tolist() == low.tolist()
        assert env.gains_for(np.array([1.0, 5.0, 1.0])).as_array().tolist() == high.tolist()  # clipped to 1
        action = env.action_for(HAND_TUNED)
        np.testing.assert_allclose(env.gains_for(action).as_array(), HAND_TUNED.as_array(), rtol=1e-12)
        with pytest.raises(ValueError, match="finite"):
            env.gains_for(np.array([np.nan, 0.0, 0.0]))
        _obs, rewards, (_t, _tr, info) = run(env, lambda i: action, seed=5)
        gains = env.gains_for(action)
        expected = run_episode(info["reset"]["initial_condition"], FixedGainsPolicy(gains))
        assert rewards.sum() == pytest.approx(expected.total_reward, abs=1e-9)
        assert env.observation_space.contains(_obs[-1])
    finally:
        env.close()
