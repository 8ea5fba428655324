"""Scenario files."""

from pathlib import Path

import numpy as np
import pytest

from twin.scenario import ScenarioError, load_scenario, parse_scenario

EXAMPLES = sorted((Path(__file__).parent.parent / "examples" / "scenarios").glob("*.toml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_shipped_examples_load(path):
    s = load_scenario(path)
    assert s.name and s.duration


def test_fig7_push_is_diagonal():
    s = load_scenario(next(p for p in EXAMPLES if "fig7" in p.stem))
    v = s.impulses[0].vector
    assert v[0] == pytest.approx(v[1]) and v[2] == 0.0
    assert np.linalg.norm(v) == pytest.approx(s.impulses[0].magnitude)
    assert s.active(1.01) and not s.active(1.06)


@pytest.mark.parametrize("data,key", [
    ({"impulse": [{"kind": "force", "t": 1, "duration": 0.1, "magnitude": 1,
                   "direction": [0, 0, 0]}]}, "direction"),
    ({"impulse": [{"t": 1, "duration": -1, "magnitude": 1, "direction": [1, 0, 0]}]},
     "duration"),
    ({"initial": {"yaw_deg": 3}}, "yaw_deg"),
])
def test_bad_scenarios_name_the_key(data, key):
    with pytest.raises(ScenarioError, match=key):
        parse_scenario(data)
