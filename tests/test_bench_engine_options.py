"""`bomp bench`'s engine options: a worker count below one, both engines at once, and Dask for
the runs it does not take are refused with a message and exit code 2, before anything is planned."""

from __future__ import annotations

import pytest

from bomp_core.cli.main import main


@pytest.mark.parametrize("count", ["0", "-2", "two"])
def test_a_worker_count_below_one_is_refused(count, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "--workers", count])
    assert exit_.value.code == 2
    assert "--workers" in capsys.readouterr().err


def test_workers_and_a_scheduler_are_refused_together(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert exit_.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


@pytest.mark.parametrize("run", [["--scaling"], ["--cases", "moving"]])
def test_dask_runs_the_case_table_only(run, capsys):
    assert main(["bench", "--workers", "2", *run]) == 2
    assert "run the case table only" in capsys.readouterr().out
