"""The table bandit's starting file (tools/bandit_tables.py): the shipped one is what its command writes."""

import json
from pathlib import Path

import numpy as np
import pytest

import hopper_bringup
from hopper_core.learning.table_bandit import ModeTableBandit
from hopper_experiments.table_bandit import starting_bandit

from .tools_loader import tool

REPO = Path(__file__).resolve().parents[2]
SHIPPED = Path(hopper_bringup.__file__).parent / "schedules" / "ground-bandit.npz"


def test_the_shipped_ground_tables_are_what_the_tool_writes_from_the_headroom(tmp_path):
    headroom = json.loads((REPO / "results" / "scenarios" / "headroom.json").read_text())["scenarios"]["ground"]
    tool("bandit_tables")  # importable
    written = ModeTableBandit.load(starting_bandit("ground", headroom).save(tmp_path / "b.npz"))
    shipped = ModeTableBandit.load(SHIPPED)
    assert [t.table.tolist() for t in shipped.tables] == [t.table.tolist() for t in written.tables]
    assert (shipped.prior_mean, shipped.prior_episodes, shipped.noise_sd) == \
        (written.prior_mean, written.prior_episodes, written.noise_sd)
    assert shipped.episodes == 0 and not shipped.counts.any()
    # the best fixed gains everywhere, then k_foot 0.04, 0.02, 0 in the two rows of a patch ahead
    best = np.array([headroom["best_fixed_gains"][k] for k in ("k_foot", "kp_att", "kd_att")])
    assert shipped.tables[0].table.tolist() == [best.tolist()] * 4
    assert [t.table[2:, 0].tolist() for t in shipped.tables[1:]] == [[0.04] * 2, [0.02] * 2, [0.0] * 2]
    assert shipped.prior_mean == pytest.approx(headroom["atr_best_fixed"] * 800 / 500)  # 8 s episodes, returns


def test_a_scenario_without_designed_tables_is_refused_by_name():
    with pytest.raises(ValueError, match="no designed tables for scenario 'speed'"):
        starting_bandit("speed", {})
