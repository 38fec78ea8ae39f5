"""The committed results files are plain JSON data: numbers, arrays and objects, never JSON or reprs in strings."""

import json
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


@pytest.mark.parametrize("path", sorted(RESULTS.glob("*/summary.json")), ids=lambda p: p.parent.name)
def test_a_summary_is_strict_json_with_no_encoded_data_in_strings(path):
    data = json.loads(path.read_text(), parse_constant=strict)
    encoded = [(where, text[:40]) for where, text in strings(data)
               if text[:1] in "[{" or "(" in text]
    assert not encoded, f"{path}: values stored as text: {encoded}"
