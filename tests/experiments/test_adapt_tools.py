"""tools/adapt_compare.py and tools/start_effect.py on numbers made so that their answers are known."""

import numpy as np
import pytest

from hopper_core.learning.baseline import StartBaseline
from hopper_experiments.adapt import AdaptConfig

from .tools_loader import tool


def test_the_paired_comparison_is_the_mean_difference_per_window():
    config = AdaptConfig()
    episodes = config.episodes_before + config.episodes_after
    first = [{"profile": "default", "seed": s, "gp_ucb": [450.0] * 100 + [470.0 + s] * 100} for s in range(3)]
    second = [{"profile": "default", "seed": s, "gp_ucb": [450.0] * episodes} for s in range(3)]
    windows = tool("adapt_compare").paired(first, second, "default", config)
    assert windows["before"] == [0.0, 0.0, 0.0]
    mean, low, high = windows["after"]
    assert mean == pytest.approx(21.0) and 20.0 <= low <= mean <= high <= 22.0
    assert windows["76-100"][0] == pytest.approx(21.0)


def test_the_start_s_share_and_what_a_baseline_leaves_of_it():
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.normal(0, 0.5, (200, 2)), rng.normal(0, 0.3, (200, 2))])
    effect = -900.0 * np.hypot(states[:, 2], states[:, 3]) ** 2
    returns = np.array([450.0 + 10.0 * g + effect + rng.normal(0, 10, 200) for g in range(4)])  # 4 gain vectors
    baseline = StartBaseline.fit(np.tile(states, (4, 1)), returns.ravel())
    figures = tool("start_effect").profile_figures(returns, states, baseline)
    assert figures["variance_of_the_start"] == pytest.approx(np.var(effect), rel=0.05)
    assert figures["variance_after_baseline"] < 0.05 * figures["variance_one_gain_vector"]
    assert figures["best_rescaling"] == pytest.approx(1.0, abs=0.05)
    assert figures["start_r2_ridge_cv"] > 0.8
