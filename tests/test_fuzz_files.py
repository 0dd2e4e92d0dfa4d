"""Seeded fuzzing of every file kind the field CLI reads (plan, agent config, fault file,
mission): each malformed file either loads or gives an InputError whose every problem names
its path or the file, in words — never another exception.  The generator and the loaders
are bench/fuzz_files.py's (`mortar bench fuzz-files` measures the same over more seeds)."""

from __future__ import annotations

from collections import Counter

import pytest

from bench import fuzz_files
from planner.fields import Problem


@pytest.fixture(scope="module")
def ctx():
    return fuzz_files.Context()


@pytest.fixture(scope="module")
def results(ctx):
    # Three rounds of every mutation per kind, then random mutations from other seeds.
    n = 3 * len(fuzz_files.MUTATIONS)
    return fuzz_files.fuzz(n, seed=0, ctx=ctx) + fuzz_files.fuzz(25, seed=5000, ctx=ctx)


@pytest.mark.parametrize("kind", fuzz_files.KINDS)
def test_no_malformed_file_crashes_or_gets_an_unclear_error(results, kind):
    mine = [r for r in results if r.case.kind == kind]
    bad = [f"#{r.case.seed} {r.case.mutation}: {r.outcome}: {r.detail}" for r in mine
           if r.outcome in ("crash", "unclear")]
    assert not bad, "\n".join(bad)
    counts = Counter(r.outcome for r in mine)
    assert counts["clear"] >= 0.7 * len(mine), counts     # most mutations must be refused


def test_mutations_that_never_give_a_valid_file_are_refused(results):
    wrong = [f"{r.case.kind} #{r.case.seed} {r.case.mutation}: {r.outcome}" for r in results
             if r.case.mutation in fuzz_files.MUST_FAIL and r.outcome != "clear"
             and not (r.case.kind == "fault file" and r.case.mutation == "empty")]
    assert not wrong, wrong
    tried = {r.case.mutation for r in results}
    assert tried == set(fuzz_files.MUTATIONS)             # every mutation was exercised


def test_cases_are_reproducible(ctx):
    for kind in fuzz_files.KINDS:
        assert fuzz_files.make_case(ctx, kind, 31) == fuzz_files.make_case(ctx, kind, 31)
        assert fuzz_files.make_case(ctx, kind, 31) != fuzz_files.make_case(ctx, kind, 32)


def test_the_clearness_test_can_fail():
    assert fuzz_files.is_clear([Problem("agents", "expected a mapping, got a number", "p")]) == ""
    assert fuzz_files.is_clear([Problem("", "not a valid plan: 'int' object has no attribute "
                                            "'items'", "p")]).startswith("Python's words")
    assert fuzz_files.is_clear([Problem("", "something is wrong")]).startswith("neither")
    assert fuzz_files.is_clear([]) != ""
