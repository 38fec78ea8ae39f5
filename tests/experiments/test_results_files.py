"""The committed results files are plain JSON data: numbers, arrays and objects, never JSON or reprs in strings."""

import json
import re
from pathlib import Path

import pytest

RESULTS = Path(__file__).resolve().parents[2] / "results"


def strings(value, where=""):
    if isinstance(value, dict):
        for key, item in value.items():
            yield from strings(item, f"{where}.{key}")
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from strings(item, f"{where}[{i}]")
    elif isinstance(value, str):
        yield where, value


def strict(constant: str) -> None:
    raise ValueError(f"{constant} is not JSON (use null for a missing number)")


@pytest.mark.parametrize("path", sorted([*RESULTS.glob("*/summary.json"), *RESULTS.glob("scenarios/*.json")]),
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_a_summary_is_strict_json_with_no_encoded_data_in_strings(path):
    data = json.loads(path.read_text(), parse_constant=strict)
    encoded = [(where, text[:40]) for where, text in strings(data)
               if (text[:1] and text[:1] in "[{") or re.match(r"[A-Za-z_]\w*\(", text)]  # JSON, or a repr
    assert not encoded, f"{path}: values stored as text: {encoded}"


def test_the_headroom_results_were_measured_on_the_scenarios_and_held_out_sets_of_today():
    from hopper_core.task.scenarios import SCENARIOS
    from hopper_experiments.headroom import heldout_fingerprint

    path = RESULTS / "scenarios" / "headroom.json"
    if not path.exists():
        pytest.skip("no headroom results committed")
    measured = json.loads(path.read_text())["scenarios"]
    assert set(measured) == set(SCENARIOS)
    for name, r in measured.items():
        assert r["scenario"] == SCENARIOS[name].to_dict(), f"{name}: the suite changed since it was measured"
        assert r["heldout_fingerprint"] == heldout_fingerprint(SCENARIOS[name], r["n_heldout"]), \
            f"{name}: the held-out episodes are drawn differently today: re-run make headroom"
