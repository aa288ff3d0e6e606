"""docs/node.md's parameter table is the node's: generated from `bomp_ros.params.SPECS` by
scripts/make_node_reference.py, and this test fails when the committed page differs."""

from __future__ import annotations

import dataclasses
import importlib.util
import re

import pytest

from bomp_ros.params import SPECS
from docs_blocks import ROOT

SCRIPT = ROOT / "scripts" / "make_node_reference.py"


@pytest.fixture(scope="module")
def generator():
    spec = importlib.util.spec_from_file_location("make_node_reference", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows(page: str) -> dict[str, list[str]]:
    block = page[page.index("<!-- BEGIN parameters"):page.index("<!-- END parameters -->")]
    rows = [line for line in block.splitlines() if line.startswith("| `")]
    return {re.match(r"\| `(\w+)`", r).group(1): [c.strip() for c in r.strip("|").split(" | ")] for r in rows}


def _parsed(cell: str, kind: type) -> bool | int | float | str:
    text = cell.strip("`")
    if kind is bool:
        return {"true": True, "false": False}[text]
    if kind is str:
        return text.strip('"')
    return kind(text)


def test_the_committed_table_is_the_generated_one(generator):
    page = generator.PAGE.read_text()
    assert generator.with_table(page) == page, "docs/node.md is stale: run scripts/make_node_reference.py"
    assert generator.main(["--check"]) == 0


def test_every_declared_parameter_has_its_row_with_default_and_range(generator):
    rows = _rows(generator.PAGE.read_text())
    assert list(rows) == [s.name for s in SPECS]
    for spec in SPECS:
        row = rows[spec.name]
        assert _parsed(row[2], type(spec.default)) == spec.default, (spec.name, row)
        if spec.min_value is not None:
            assert row[3] == f"{spec.min_value:g} … {spec.max_value:g}", (spec.name, row)
        assert (row[4] == "yes") == spec.read_only, (spec.name, row)


def test_a_changed_parameter_makes_the_check_fail(generator, monkeypatch, tmp_path, capsys):
    changed = (dataclasses.replace(SPECS[0], default="map"), *SPECS[1:])
    monkeypatch.setattr(generator, "SPECS", changed)
    page = tmp_path / "node.md"
    page.write_text(generator.PAGE.read_text())
    monkeypatch.setattr(generator, "PAGE", page)
    assert generator.main(["--check"]) == 1
    assert "differs" in capsys.readouterr().out
