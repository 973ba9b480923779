"""Scenario loading: the shipped files match the paper and bad files name the bad key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sim.scenario import ScenarioError, load_scenario, scenario_names, scenario_text, team_layout_name


def test_shipped_scenarios_are_listed_and_load() -> None:
    names = scenario_names()
    assert {"paper", "paper-random", "large"} <= set(names)
    for name in names:
        assert load_scenario(name).name == name


def test_paper_scenario_is_tables_1_and_2() -> None:
    s = load_scenario("paper")
    assert s.space.size == (14.0, 14.0, 3.0)
    assert s.uav.starts == ((1.0, 1.0, 2.0), (4.5, 1.0, 2.0), (8.0, 1.0, 2.0), (11.5, 1.0, 2.0))
    assert [o.position for o in s.obstacles] == [(3.0, 2.0, 1.5), (6.0, 7.0, 2.5), (9.0, 12.0, 1.5)]
    assert [o.motion for o in s.obstacles] == ["static", "patrol", "static"]
    assert [t.position for t in s.targets] == [(2.0, 13.0, 1.5), (7.0, 13.0, 2.0), (12.0, 13.0, 1.5)]
    r = s.reward
    assert (r.r0, r.r1, r.r2, r.r3, r.r4, r.r5, r.r6) == (100, 1000, -1, -10, -100, -100, -10)
    assert r.delta == (0.4, 0.2, 0.1, 0.2, 0.1)
    assert s.uav.speed == 0.2 and s.uav.avoid_distance == 0.2
    assert s.training.epsilon == 0.5 and s.training.gamma == 0.99
    assert s.uav.action_set == "paper5"


def test_large_scenario_meets_its_minimum_size() -> None:
    s = load_scenario("large")
    assert all(a >= b for a, b in zip(s.space.size, (40, 40, 6), strict=True))
    assert s.n_uav == 8 and s.n_targets == 6 and s.n_obstacles == 12
    assert s.random_layout is not None and s.random_layout.n_moving_obstacles == 4


def test_hash_ignores_file_location(tmp_path: Path) -> None:
    text, _ = scenario_text("paper")
    copy = tmp_path / "copy.toml"
    copy.write_text(text)
    assert load_scenario(copy).sha256 == load_scenario("paper").sha256
    changed = tmp_path / "changed.toml"
    changed.write_text(text.replace("radar_range = 2.0", "radar_range = 2.5"))
    assert load_scenario(changed).sha256 != load_scenario("paper").sha256


def _write_modified(tmp_path: Path, old: str, new: str) -> Path:
    text, _ = scenario_text("paper")
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("radar_range = 2.0", "radar_range = -1.0", "uav.radar_range"),
        ("radar_range = 2.0", "radar_rnage = 2.0", "uav.radar_rnage"),
        ("peer_reflex = true", "peer_reflex = 1", "uav.peer_reflex"),
        ("r0 = 100.0", "r0 = \"lots\"", "reward.r0"),
        ("delta = [0.4, 0.2, 0.1, 0.2, 0.1]", "delta = [0.5, 0.2, 0.1, 0.2, 0.1]", "reward.delta"),
        ("size = [14.0, 14.0, 3.0]", "size = [14.0, 14.0]", "space.size"),
        ("action_set = \"paper5\"", "action_set = \"teleport\"", "uav.action_set"),
        ("max_steps = 150", "max_steps = 50", "episode.max_steps"),
        ("position = [2.0, 13.0, 1.5]", "position = [2.0, 23.0, 1.5]", "targets[0].position"),
        ("radius = 0.5               # [chosen] obstacle radius (5 m)", "radius = 0", "obstacles[0].radius"),
        ("epsilon = 0.5", "epsilon = 1.5", "training.epsilon"),
        ("motion = \"patrol\"", "motion = \"teleport\"", "obstacles[1].motion"),
        ("lat_deg = 47.397742", "lat_deg = 147.0", "home.lat_deg"),
        ("step_s = 0.5", "step_s = nan", "space.step_s"),
    ],
)
def test_bad_values_name_the_key_and_file(tmp_path: Path, old: str, new: str, key: str) -> None:
    path = _write_modified(tmp_path, old, new)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert f"'{key}'" in str(err.value)
    assert str(path) in str(err.value)


def test_unknown_top_level_table_is_rejected(tmp_path: Path) -> None:
    text, _ = scenario_text("paper")
    path = tmp_path / "extra.toml"
    path.write_text(text + "\n[wind]\nspeed = 3\n")
    with pytest.raises(ScenarioError, match="'wind' is not a known key"):
        load_scenario(path)


def test_not_toml_and_unknown_name(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("name = [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load_scenario("nope")


def test_derived_units() -> None:
    s = load_scenario("paper")
    assert s.space.grid_shape == (14, 14, 3)
    assert math.isclose(s.speed_m_s, 0.2 * 10.0 / 0.5)


def test_team_size_override_keeps_the_row_and_revalidates() -> None:
    """``load_scenario(..., n_uav=N)``: N starts on the scenario's own row (large's 8 are the shipped
    row exactly), a new name and digest, and the team-dependent attrition rule checked again."""
    large = load_scenario("large")
    same = load_scenario("large", n_uav=8)
    assert same.uav.starts == large.uav.starts
    assert same.name == "large-8uav"
    wide = load_scenario("large", n_uav=32)
    assert wide.uav.count == 32
    xs = [s[0] for s in wide.uav.starts]
    assert xs == sorted(xs) and min(xs) > 0 and max(xs) < wide.space.size[0]
    assert {(s[1], s[2]) for s in wide.uav.starts} == {large.uav.starts[0][1:]}
    assert wide.sha256 != large.sha256
    assert load_scenario("attrition", n_uav=16).attrition is not None
    with pytest.raises(ScenarioError, match="at least 1 UAV"):
        load_scenario("large", n_uav=0)


def test_the_name_of_a_team_layout_loads_it_again() -> None:
    """Every process of a swarm loads ``--scenario swarm32-64uav`` as swarm32 laid out for 64."""
    wide = load_scenario("swarm32", n_uav=64)
    again = load_scenario(wide.name)
    assert again.name == "swarm32-64uav" and again.uav.count == 64
    assert again.sha256 == wide.sha256
    assert team_layout_name("swarm32") is None and team_layout_name("swarm32-uav") is None
    with pytest.raises(ScenarioError, match="unknown scenario 'nosuch-4uav'"):
        load_scenario("nosuch-4uav")
