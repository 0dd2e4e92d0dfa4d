"""The table1 and scaling benchmarks run end to end on a tiny set and report honestly."""

from __future__ import annotations

import csv
import math

import pytest

from bench import report, scaling, table1
from bench.report import SolverSpec


def test_table1_small_run_rows_and_report(tmp_path):
    csv_path = tmp_path / "t.csv"
    specs = [SolverSpec("auction", "auction", "mortar"),
             SolverSpec("auction-paper", "auction", "paper")]
    lines = []
    rows = table1.run(seed=3, count=2, time_limit=30, specs=specs, progress=lines.append,
                      csv_path=csv_path)
    assert len(lines) == 2 and all("checks ok" in x for x in lines)
    assert len(rows) == 2 * 5 * 3
    for r in rows:
        assert r.check_ok and r.exact_proven
        assert r.gap >= -1e-9                    # nothing beats a proven optimum
        if r.solver == "exact":
            assert r.gap == 0 and r.ratio_makespan == 1 and math.isfinite(r.cpsat_time_s)
    with open(csv_path) as f:
        assert len(list(csv.DictReader(f))) == len(rows)
    body = table1.markdown(rows, 3, 2, 30, "mortar bench table1 --missions 2", 1.0, csv_path)
    assert "11.15 %" in body and "42.38 %" in body and "8.18 %" in body
    assert "proven optimal in 10 of 10" in body
    assert "gpgp rows absent" in body            # no gpgp in this run: says so


def test_summary_mean_and_sample_sd():
    m, sd, n = report.mean_sd([0.0, 0.1, 0.2, float("nan")])
    assert (round(m, 12), round(sd, 12), n) == (0.1, 0.1, 3)


def test_a_failed_plan_is_reported_not_hidden(mission1, monkeypatch):
    from planner.problem import derive_problem
    from planner.solvers import SolveOptions

    def broken(*_a, **_k):
        raise RuntimeError("boom")

    monkeypatch.setattr(report, "plan_mission", broken)
    out = report.run_solver(mission1, derive_problem(mission1),
                            SolverSpec("auction", "auction"), SolveOptions())
    assert not out.ok and "RuntimeError: boom" in out.error


def test_update_section_rewrites_only_its_own_section(tmp_path):
    doc = tmp_path / "B.md"
    report.update_section("table1", "first", doc)
    report.update_section("scaling", "other", doc)
    report.update_section("table1", "second", doc)
    text = doc.read_text()
    assert "second" in text and "first" not in text and "other" in text
    assert text.count("<!-- BEGIN table1 -->") == 1


def test_scaling_measures_in_fresh_processes(tmp_path):
    specs = [SolverSpec("auction", "auction"), SolverSpec("exact", "exact")]
    rows = scaling.run(sizes=[10], agents=[3], solvers=specs, exact_limit=10,
                       python_memory=True, progress=None, csv_path=tmp_path / "s.csv")
    assert [r.solver for r in rows] == ["auction", "exact"]
    auction, exact = rows
    assert auction.check_ok and exact.check_ok and exact.proven_optimal
    assert auction.objective <= exact.objective + 1e-9
    assert auction.peak_rss_mb > 0 and auction.python_peak_mb > 0
    assert math.isnan(exact.python_peak_mb)
    scaling.plot(rows, tmp_path / "s.png")
    assert (tmp_path / "s.png").stat().st_size > 0
    body = scaling.markdown(rows, "mortar bench scaling", 10, 1.0, tmp_path / "s.png")
    assert "OPTIMAL" in body and "Scale target" in body


def test_cli_table1_writes_csv_and_section(tmp_path, capsys):
    from mortar.cli import main

    doc = tmp_path / "B.md"
    code = main(["bench", "table1", "--missions", "1", "--solvers", "auction",
                 "--csv", str(tmp_path / "t.csv"), "--out", str(doc)])
    assert code == 0
    assert "<!-- BEGIN table1 -->" in doc.read_text()
    assert "[ 1/1]" in capsys.readouterr().out


def test_cli_refuses_bad_arguments(capsys):
    from mortar.cli import main

    assert main(["bench", "scaling", "--agents", "5"]) == 1
    assert "--agents" in capsys.readouterr().err
    assert main(["bench", "table1", "--solvers", "nope"]) == 1
