"""Scenario files: the bundled cases load, and bad input fails with an error naming the field."""

import math

import numpy as np
import pytest
import shapely
import yaml

from bomp_core.geometry.polygons import PolygonError
from bomp_core.model.scenario import ScenarioError, bundled_scenarios, load_scenario, parse_scenario, scenario_to_dict
from bomp_ros.world.obstacles import to_pieces
from bomp_ros.params import ConfigError, parse_footprint

BASE = {
    "name": "t",
    "vehicle": {"model": "unicycle", "preset": "burger"},
    "limits": {"v_max_mps": 0.22, "omega_max_radps": 2.84},
    "start": {"x": 0.0, "y": 0.0, "theta": 0.0},
    "goal": {"x": 1.0, "y": 0.0, "theta": 0.0},
    "obstacles": [[[0.4, 0.3], [0.6, 0.3], [0.6, 0.5], [0.4, 0.5]]],
}


def _with(**changes):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    for dotted, value in changes.items():
        node = data
        *path, last = dotted.split("__")
        for key in path:
            node = node[key]
        node[last] = value
    return data


def test_all_bundled_scenarios_load():
    paths = bundled_scenarios()
    names = {p.stem for p in paths}
    assert {f"S{s}C{c}" for s in range(1, 5) for c in range(1, 4)} <= names
    assert "tb3_experiment" in names
    for p in paths:
        problem = load_scenario(p)
        assert problem.obstacles


def test_paper_case_geometry_matches_the_paper():
    s1c1 = load_scenario(bundled_scenarios("S1C1")[0])
    assert s1c1.vehicle.name == "paper_car" and s1c1.vehicle.wheelbase_m == 2.8
    assert (s1c1.start.pose.x, s1c1.start.pose.y) == (-6.0, -2.75)
    # O1 at (-5.6, 0.6, -10 deg) spans [0, L] x [0, W]: its far corner lies at R(-10°)(L, W) + origin
    corner = np.array([-5.6, 0.6]) + np.array(
        [[math.cos(-0.1745329), -math.sin(-0.1745329)], [math.sin(-0.1745329), math.cos(-0.1745329)]]
    ) @ np.array([4.689, 1.942])
    assert np.min(np.linalg.norm(s1c1.obstacles[0] - corner, axis=1)) < 1e-3


def test_round_trip_through_dict():
    problem = parse_scenario(BASE)
    again = parse_scenario(scenario_to_dict(problem))
    assert again.vehicle == problem.vehicle
    assert np.allclose(again.obstacles[0], problem.obstacles[0])


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"obstacles": [[[0.4, 0.3], [0.6, 0.3]]]}, "obstacles[0]"),  # fewer than 3 points
        ({"obstacles": [[[0.4, 0.3], [0.6, 0.3], [0.6, 0.3], [0.4, 0.3]]]}, "obstacles[0]"),  # 2 distinct
        ({"obstacles": [[[0.4, 0.3], [float("nan"), 0.3], [0.6, 0.5]]]}, "obstacles[0]"),
        ({"obstacles": [[[0.4, 0.3], [float("inf"), 0.3], [0.6, 0.5]]]}, "obstacles[0]"),
        ({"obstacles": [[[3, 0], [5, 2], [5, 0], [3, 2], [4, 1.2]]]}, "obstacles[0]"),  # self-intersecting
        ({"start__x": float("nan")}, "start.x"),
        ({"goal__theta": "north"}, "goal.theta"),
        ({"start__x": 0.5, "start__y": 0.4}, "start"),  # start footprint overlaps the obstacle
        ({"goal__x": 0.5, "goal__y": 0.35}, "goal"),  # goal footprint overlaps the obstacle
        ({"vehicle__model": "tank"}, "vehicle.model"),
        ({"vehicle__preset": "roomba"}, "preset"),
        ({"vehicle__preset": "paper_car"}, "vehicle.preset"),  # a bicycle preset on a unicycle
        ({"limits__v_max_mps": -1.0}, "v_max_mps"),
        ({"limits__wheelbase": 1.0}, "limits"),
    ],
)
def test_bad_input_names_the_field(changes, field):
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse_scenario(_with(**changes))


def test_non_convex_obstacle_is_decomposed():
    u_wall = [[0.4, 0.3], [0.9, 0.3], [0.9, 0.8], [0.8, 0.8], [0.8, 0.4], [0.5, 0.4], [0.5, 0.8], [0.4, 0.8]]
    problem = parse_scenario(_with(obstacles=[u_wall]))
    assert len(problem.obstacles) == 3
    total = sum(shapely.Polygon(o).area for o in problem.obstacles)
    assert total == pytest.approx(0.5 * 0.1 + 2 * 0.4 * 0.1, rel=1e-9)


CROSSED = [[0.4, 0.3], [0.6, 0.5], [0.6, 0.3], [0.4, 0.5]]  # a square's corners in a crossing order


def test_a_crossed_ring_is_rejected_by_the_loader_and_the_node_alike():
    """A self-intersecting ring is malformed input wherever it comes in: a scenario's obstacle or
    footprint, the node's obstacles topic and its footprint parameter each reject it, naming the
    field; the same corners in ring order are accepted everywhere."""
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]: self-intersecting"):
        parse_scenario(_with(obstacles=[CROSSED]))
    crossed_car = {"model": "unicycle", "footprint": [[0.1, 0.1], [-0.1, -0.1], [0.1, -0.1], [-0.1, 0.1]]}
    with pytest.raises(ScenarioError, match="vehicle.footprint: self-intersecting"):
        parse_scenario(_with(vehicle=crossed_car))
    with pytest.raises(PolygonError, match="obstacle id 7: self-intersecting"):
        to_pieces(CROSSED, "obstacle id 7")
    with pytest.raises(ConfigError, match="footprint: self-intersecting"):
        parse_footprint(str(crossed_car["footprint"]))
    ring = [CROSSED[0], CROSSED[2], CROSSED[1], CROSSED[3]]
    assert len(parse_scenario(_with(obstacles=[ring])).obstacles) == 1
    assert len(to_pieces(ring, "obstacle id 7")[0]) == 1
    assert parse_footprint("[[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]]") is not None


def test_unreadable_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("start: [unclosed")
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(bad)


# A TPCAP case row: start, goal, 2 obstacles of 3 and 6 vertices (the second an L, not convex).
TPCAP_TRIANGLE = [(4.0, 3.0), (6.0, 3.0), (5.0, 4.5)]
TPCAP_L = [(-4.0, 4.0), (0.0, 4.0), (0.0, 5.0), (-3.0, 5.0), (-3.0, 8.0), (-4.0, 8.0)]


def _tpcap_row(triangle=TPCAP_TRIANGLE, ell=TPCAP_L) -> str:
    coords = [c for vertex in (*triangle, *ell) for c in vertex]
    return ",".join(str(v) for v in [0.0, -2.0, 0.1, 9.0, 1.0, 1.5708, 2, len(triangle), len(ell), *coords]) + "\n"


def test_a_tpcap_case_loads_as_the_paper_car_among_its_polygons(tmp_path):
    path = tmp_path / "Case7.csv"
    path.write_text(_tpcap_row())
    problem = load_scenario(path)
    assert problem.name == "Case7" and problem.vehicle.name == "paper_car"
    assert (problem.start.pose.x, problem.start.pose.y, problem.start.pose.theta) == (0.0, -2.0, 0.1)
    assert (problem.goal.pose.x, problem.goal.pose.y, problem.goal.pose.theta) == (9.0, 1.0, 1.5708)
    union = shapely.union_all([shapely.Polygon(p) for p in problem.obstacles])
    expected = shapely.union_all([shapely.Polygon(TPCAP_TRIANGLE), shapely.Polygon(TPCAP_L)])
    assert len(problem.obstacles) >= 3  # the L comes in convex pieces
    assert union.symmetric_difference(expected).area < 1e-9


@pytest.mark.parametrize("text, message", [
    ("0,0,0,9,1,0,1,3,4,3,6,3\n", r"the vertex counts \[3\] need 6 coordinates, got 4"),
    ("0,0,0,9,1,0,2,3\n", "2 obstacles need 2 vertex counts"),
    ("0,0,0,9,1,0,1,2.5,4,3,6,3,5,4\n", "vertex count of obstacle 0: must be a whole number"),
    ("0,0,0,9,x,0,0\n", "number 5: not a number"),
    ("0,0,0,9\n", "expected at least 7 numbers"),
])
def test_a_malformed_tpcap_case_is_an_error_naming_what_is_wrong(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=f"bad.csv: not a TPCAP case: {message}"):
        load_scenario(path)


def test_a_tpcap_start_inside_an_obstacle_is_refused(tmp_path):
    path = tmp_path / "blocked.csv"
    path.write_text(_tpcap_row(triangle=[(-1.0, -4.0), (3.0, -4.0), (1.0, 0.0)]))
    with pytest.raises(ScenarioError, match="start"):
        load_scenario(path)
