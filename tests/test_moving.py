"""Moving obstacles without the solver: their motions, the footprint test at the same instant, the
validation of a driven motion against where each obstacle then is, and the scenario format."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from bomp_core.cli.main import main as bomp_main
from bomp_core.geometry.motion import ConstantVelocity, PoseTrack, polygons_at, vertex_rates
from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start, endpoint_collision
from bomp_core.model.scenario import ScenarioError, parse_scenario, scenario_to_dict
from bomp_core.model.vehicles import BURGER, footprint_array
from bomp_core.ocp.rollout import rollout
from bomp_core.validation import validate

SQUARE = np.array([[0.0, 0.0], [0.3, 0.0], [0.3, 0.3], [0.0, 0.3]])


def straight(distance_m: float, speed_mps: float = 0.2, step_s: float = 0.05):
    """The burger driving along +x at speed, rest to rest (short ramps), from the origin."""
    t_f = distance_m / speed_mps + 0.2
    times = np.arange(0.0, t_f + 1e-9, step_s)
    v = np.clip(np.minimum(times, t_f - times) / 0.1, 0.0, 1.0) * speed_mps
    v[[0, -1]] = 0.0
    return rollout(BURGER, times, np.zeros(3), np.vstack([v, np.zeros_like(v)]))


def problem_with(obstacles, motions, goal_x: float) -> PlanningProblem:
    return PlanningProblem(BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(goal_x, 0.0, 0.0), 0.05, 0.1),
                           tuple(obstacles), 0.05, motions=tuple(motions))


def shapely_hits(problem: PlanningProblem, motion, n: int = 4000) -> int:
    """An independent count: the footprint (shapely) against every obstacle moved to each time."""
    times = np.linspace(0.0, motion.t_final_s, n)
    states, _ = motion.at(times)
    feet = footprints_at(footprint_array(BURGER), states[:3].T)
    hits = 0
    for j, obstacle in enumerate(problem.obstacles):
        places = polygons_at(obstacle, problem.motion(j), times)
        hits += int(np.sum(shapely.intersects(shapely.polygons(feet), shapely.polygons(places))))
    return hits


# ---------------------------------------------------------------------------- motions
def test_a_pose_track_moves_the_polygon_rigidly_and_holds_it_outside_its_times():
    track = PoseTrack(np.array([[1.0, 2.0, 0.0, 0.0], [3.0, 2.0, 2.0, math.pi / 2]]))
    before, mid, after = polygons_at(SQUARE + [2.0, 0.0], track, np.array([0.0, 2.0, 9.0]))
    assert np.allclose(before, SQUARE + [2.0, 0.0])  # held at the first pose before it
    # Half way: the pivot (2, 0) moved to (2, 1), turned by π/4 about it.
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    expect = (SQUARE @ np.array([[c, s], [-s, c]])) + [2.0, 1.0]
    assert np.allclose(mid, expect)
    assert np.allclose(after, (SQUARE @ np.array([[0.0, 1.0], [-1.0, 0.0]])) + [2.0, 2.0])


@pytest.mark.parametrize("motion", [ConstantVelocity((0.3, -0.1)),
                                    PoseTrack(np.array([[0.0, 1.0, 1.0, 0.0], [2.0, 2.0, 1.5, 1.0],
                                                        [4.0, 2.0, 3.0, -0.5]]))])
def test_vertex_rates_are_the_time_derivative_of_the_polygon(motion):
    times = np.array([0.3, 1.1, 2.7, 3.9])
    h = 1e-6
    numeric = (polygons_at(SQUARE, motion, times + h) - polygons_at(SQUARE, motion, times - h)) / (2 * h)
    assert np.allclose(vertex_rates(SQUARE, motion, times), numeric, atol=1e-5)


def test_a_track_that_begins_before_the_start_is_rebased_to_the_polygon_at_t0():
    track = PoseTrack(np.array([[-2.0, 0.0, 0.0, 0.0], [2.0, 4.0, 0.0, 0.0]]))
    problem = problem_with([SQUARE + [5.0, 5.0]], [track], 1.0)
    assert np.allclose(np.sort(problem.obstacles[0], axis=0), np.sort(SQUARE + [7.0, 5.0], axis=0))
    assert np.allclose(polygons_at(problem.obstacles[0], problem.motion(0), np.array([2.0]))[0].min(axis=0),
                       [9.0, 5.0])


# ---------------------------------------------------------------------------- the same instant
def test_a_crossing_obstacle_is_met_where_it_is_when_the_robot_gets_there():
    # A box crossing the line y = 0 at x = 1 reaches it at t = 5 s; the robot gets there at t ≈ 5 s.
    crossing = problem_with([SQUARE + [0.85, 0.75]], [ConstantVelocity((0.0, -0.15))], 2.0)
    motion = straight(2.0)
    report = validate(crossing, motion)
    assert not report.ok and any("obstacle 0" in r for r in report.reasons)
    assert report.collisions[0].time_s == pytest.approx(4.2, abs=0.6)
    assert shapely_hits(crossing, motion) > 0
    # The same box frozen at t = 0 is never touched: a snapshot hides the collision.
    frozen = crossing.frozen_at(0.0)
    assert validate(frozen, motion).ok and shapely_hits(frozen, motion) == 0


def test_a_point_is_inside_a_moving_obstacle_where_the_obstacle_is_at_the_points_time():
    # The box crosses y = 0 from t = 5 s (its lower edge at 0.75 m, coming down at 0.15 m/s).
    obstacles = problem_with([SQUARE + [0.85, 0.75], SQUARE + [3.0, -0.15]], [ConstantVelocity((0.0, -0.15)),
                             ConstantVelocity((0.0, 0.0))], 2.0).timed_obstacles()
    points = np.array([[1.0, 0.0], [1.0, 0.0], [3.1, 0.0], [2.5, 0.0]])
    assert obstacles.inside(points, np.array([0.0, 6.0, 0.0, 6.0])).tolist() == [False, True, True, False]


def test_an_obstacle_that_has_passed_is_clear_and_its_clearance_is_reported():
    passed = problem_with([SQUARE + [0.85, 0.2]], [ConstantVelocity((0.0, 0.3))], 2.0)
    report = validate(passed, straight(2.0))
    assert report.ok, report.reasons
    assert 0.0 < report.min_clearance_moving_m < math.inf


def test_a_robot_at_rest_at_the_goal_must_not_be_run_into_after_arrival():
    # The box reaches the goal 2 s after the robot arrives there.
    late = problem_with([SQUARE + [1.85, 2.55]], [ConstantVelocity((0.0, -0.2))], 2.0)
    motion = straight(2.0)
    assert shapely_hits(late, motion) == 0
    report = validate(late, motion)
    assert not report.ok and any("at rest at the goal" in r for r in report.reasons)


def test_a_fast_obstacle_is_sampled_in_its_own_frame():
    # 2 m/s across the path: between two 1 cm steps of the robot it moves 10 cm.
    fast = problem_with([np.array([[0.0, 0.0], [0.05, 0.0], [0.05, 0.05], [0.0, 0.05]]) + [0.9, 10.6]],
                        [ConstantVelocity((0.0, -2.0))], 2.0)
    motion = straight(2.0)
    assert shapely_hits(fast, motion, n=40000) > 0
    assert not validate(fast, motion).ok


def test_a_goal_an_obstacle_crosses_is_not_infeasible_but_one_it_stays_on_is():
    crossing = problem_with([SQUARE + [1.85, 1.0]], [ConstantVelocity((0.0, -0.2))], 2.0)
    assert endpoint_collision(crossing) is None
    staying = problem_with([SQUARE + [1.85, 1.0]], [PoseTrack(np.array([[0.0, 1.85, 1.0, 0.0],
                                                                        [5.0, 1.85, -0.15, 0.0]]))], 2.0)
    blocked = endpoint_collision(staying)
    assert blocked is not None and blocked.end == "goal"


# ---------------------------------------------------------------------------- scenario files
BASE = {
    "name": "m", "vehicle": {"model": "unicycle", "preset": "burger"},
    "limits": {"v_max_mps": 0.22, "omega_max_radps": 2.84},
    "start": {"x": 0.0, "y": 0.0, "theta": 0.0}, "goal": {"x": 2.0, "y": 0.0, "theta": 0.0},
}


def test_moving_obstacles_load_and_write_back():
    data = dict(BASE, obstacles=[
        [[1.0, -1.0], [1.2, -1.0], [1.2, -0.8]],
        {"vertices": [[1.0, 1.0], [1.3, 1.0], [1.3, 1.3], [1.0, 1.3]], "velocity_mps": [0.0, -0.2]},
        {"vertices": [[3.0, 1.0], [3.3, 1.0], [3.3, 1.3]], "poses": [[0.0, 3.0, 1.0, 0.0], [4.0, 3.0, 0.0, 1.0]]},
    ])
    problem = parse_scenario(data)
    assert problem.moving_indices == (1, 2)
    again = parse_scenario(yaml.safe_load(yaml.safe_dump(scenario_to_dict(problem))))
    times = np.array([0.0, 1.5, 6.0])
    for j in range(3):
        assert np.allclose(polygons_at(again.obstacles[j], again.motion(j), times),
                           polygons_at(problem.obstacles[j], problem.motion(j), times))


@pytest.mark.parametrize("obstacle, field", [
    ({"vertices": [[0, 0], [1, 0], [1, 1]], "velocity_mps": [1]}, "obstacles[0].velocity_mps"),
    ({"vertices": [[0, 0], [1, 0], [1, 1]], "velocity": [1, 0]}, "obstacles[0]: unknown key"),
    ({"velocity_mps": [1, 0]}, "obstacles[0].vertices"),
    ({"vertices": [[0, 0], [1, 0], [1, 1]], "poses": [[1, 0, 0, 0], [1, 1, 1, 1]]}, "obstacles[0].poses[1]"),
    ("a string", "obstacles[0]"),
    ([[0, 0], [1, "x"], [1, 1]], "obstacles[0][1]"),
    ([[0, 0], [1.0e300, 0], [1, 1]], "obstacles[0][1]"),
])
def test_a_malformed_obstacle_names_its_field(obstacle, field):
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse_scenario(dict(BASE, obstacles=[obstacle]))


def test_an_unknown_key_names_the_known_ones():
    with pytest.raises(ScenarioError, match=r"unknown key\(s\) \['safty_margin'\].*safety_margin"):
        parse_scenario(dict(BASE, safty_margin=0.1))


_scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True, allow_infinity=True),
                     st.text(max_size=4))
_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
    st.sampled_from(["vertices", "velocity_mps", "poses", "x", "y", "theta", "model", "preset", "bogus"]),
    inner, max_size=3), max_leaves=12)


@st.composite
def _malformed(draw):
    """A valid scenario with one part replaced by something drawn at random."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    data["obstacles"] = [[[1.0, -1.0], [1.2, -1.0], [1.2, -0.8]],
                         {"vertices": [[1.0, 1.0], [1.3, 1.0], [1.3, 1.3]], "velocity_mps": [0.0, -0.2]}]
    where = draw(st.sampled_from(["obstacle", "moving", "start", "goal", "vehicle", "top"]))
    junk = draw(_values)
    if where == "obstacle":
        data["obstacles"][0] = junk
    elif where == "moving":
        data["obstacles"][1][draw(st.sampled_from(["vertices", "velocity_mps", "poses"]))] = junk
    elif where in ("start", "goal", "vehicle"):
        data[where][draw(st.sampled_from(["x", "theta", "model", "preset", "extra"]))] = junk
    else:
        data[draw(st.sampled_from(["obstacles", "limits", "safety_margin", "typo_key"]))] = junk
    return data


KNOWN_FIELDS = ("scenario", "name", "vehicle", "limits", "start", "goal", "obstacles", "map", "safety_margin", "beta")


@settings(max_examples=300, deadline=None)
@given(_malformed())
def test_malformed_scenarios_give_an_error_naming_a_field_never_another_exception(data):
    try:
        parse_scenario(data)
    except ScenarioError as exc:
        assert str(exc).split(":", 1)[0].split(".")[0].split("[")[0] in KNOWN_FIELDS, str(exc)


def test_bomp_plan_exits_2_on_a_malformed_scenario(tmp_path: Path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(dict(BASE, obstacles=[{"vertices": [[0, 0], [1, 0], [1, 1]], "velocity_mps": "fast"}])))
    assert bomp_main(["plan", str(path), "--no-nlp-cache"]) == 2
    assert "obstacles[0].velocity_mps" in capsys.readouterr().err
