"""The planner's configuration: nested groups with the old defaults, and the one mapping that
scenario files (`planner:`), the CLI and the node's `planner_config` parameter all read."""

from __future__ import annotations

import re
from dataclasses import fields, is_dataclass

import pytest
import yaml

from bomp_core.cli.main import DEFAULT_TIME_LIMIT_S, planner_config
from bomp_core.cli.main import main as bomp
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_core.planner import DEFAULT_IPOPT, ConfigError, PlannerConfig, config_from_mapping
from bomp_ros.params import ConfigError as NodeConfigError
from bomp_ros.params import config_from_values
from docs_blocks import ROOT


def test_an_empty_mapping_is_the_default_configuration():
    assert config_from_mapping(None) == config_from_mapping({}) == PlannerConfig()


def test_nested_entries_land_in_their_groups_and_the_rest_keeps_its_defaults():
    config = config_from_mapping({"time_limit_s": 5, "mesh": "paper", "stage2": {"slots": 3, "between": [1, 3]},
                                  "search": {"grid": {"heading_bins": 36}, "time_limit_s": 1}})
    default = PlannerConfig()
    assert config.time_limit_s == 5.0 and config.mesh == "paper"
    assert config.stage2.slots == 3 and config.stage2.between == (1, 3)
    assert config.stage2.refine_per_segment == default.stage2.refine_per_segment
    assert config.search.grid.heading_bins == 36 and config.search.time_limit_s == 1.0
    assert config.search.primitives == default.search.primitives and config.stage1 == default.stage1


def test_solver_options_are_set_on_top_of_the_defaults():
    options = dict(config_from_mapping({"solver_options": {"ipopt.max_iter": 10, "ipopt.mu_init": 0.1}}).solver_options)
    assert options["ipopt.max_iter"] == 10 and options["ipopt.mu_init"] == 0.1
    assert options["ipopt.linear_solver"] == dict(DEFAULT_IPOPT)["ipopt.linear_solver"]


@pytest.mark.parametrize("data, named", [
    ({"stage2": {"slot": 3}}, "planner.stage2: unknown key"),
    ({"stage2": {"slots": -1}}, "planner.stage2.slots"),
    ({"stage2": {"slots": 2.5}}, "planner.stage2.slots"),
    ({"stage2": 5}, "planner.stage2: expected a mapping"),
    ({"hp": {"sizes": [12, "a"]}}, r"planner.hp.sizes\[1\]"),
    ({"search": {"bidirectional": "yes"}}, "planner.search.bidirectional"),
    ({"search": {"clearance": {"m": float("nan")}}}, "planner.search.clearance.m"),
    ({"mesh": "hq"}, "mesh must be one of"),
    ({"time_limit_s": 0}, "time_limit_s must be positive"),
    ([1, 2], "planner: expected a mapping"),
])
def test_a_bad_entry_is_refused_with_its_dotted_path(data, named):
    with pytest.raises(ConfigError, match=named):
        config_from_mapping(data)


def _scenario(tmp_path, planner: object) -> str:
    data = yaml.safe_load((SCENARIO_DIR / "S1C1.yaml").read_text())
    if planner is not None:
        data["planner"] = planner
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_the_cli_budget_comes_from_the_command_line_then_the_file_then_the_default(tmp_path):
    with_limit = _scenario(tmp_path, {"time_limit_s": 12, "stage2": {"slots": 3}})
    assert planner_config(with_limit, None).time_limit_s == 12.0
    assert planner_config(with_limit, None).stage2.slots == 3
    assert planner_config(with_limit, 4.0).time_limit_s == 4.0
    assert planner_config(with_limit, 0.0).time_limit_s is None  # 0: no limit
    assert planner_config(_scenario(tmp_path, None), None).time_limit_s == DEFAULT_TIME_LIMIT_S
    load_scenario(with_limit)  # the problem loader accepts the section it does not read


def test_a_scenario_planner_section_changes_the_plan(tmp_path, capsys):
    assert bomp(["plan", _scenario(tmp_path, None), "--verbose", "--no-nlp-cache"]) == 0
    assert " search " in capsys.readouterr().out
    assert bomp(["plan", _scenario(tmp_path, {"initial_guess": "line"}), "--verbose", "--no-nlp-cache"]) == 0
    assert " search " not in capsys.readouterr().out  # no Hybrid A* stage: the straight line seeds stage 1


def test_a_bad_planner_section_exits_2_naming_the_field(tmp_path, capsys):
    assert bomp(["plan", _scenario(tmp_path, {"stage1": {"nodes": "many"}})]) == 2
    err = capsys.readouterr().err
    assert "planner.stage1.nodes" in err and "Traceback" not in err


def test_the_node_parameter_reads_the_same_mapping():
    assert config_from_values({"planner_config": "{stage2: {slots: 3}}"}).planner.stage2.slots == 3
    assert config_from_values({}).planner == PlannerConfig()
    for text, named in (("{stage2: {slot: 3}}", "planner_config.stage2"), ("[1", "planner_config: not YAML")):
        with pytest.raises(NodeConfigError, match=named):
            config_from_values({"planner_config": text})


def _leaves(obj: object, prefix: str = ""):
    for f in fields(obj):
        value = getattr(obj, f.name)
        if is_dataclass(value):
            yield from _leaves(value, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", value


def test_the_reference_table_lists_every_key_with_its_default():
    page = (ROOT / "docs" / "planner.md").read_text()
    block = page[page.index("<!-- BEGIN config"):page.index("<!-- END config -->")]
    rows = dict(re.findall(r"^\| `([a-z0-9_.]+)` \| (.+?) \|", block, flags=re.M))
    leaves = dict(_leaves(PlannerConfig()))
    assert list(rows) == list(leaves)
    for key, value in leaves.items():
        if not (isinstance(value, tuple) and value and isinstance(value[0], tuple)):  # solver options: in words
            assert rows[key] == f"`{value}`", key
