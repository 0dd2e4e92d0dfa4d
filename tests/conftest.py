"""Shared test fixtures and helpers: paths of the shipped configs, a mission loader, and
the exhaustive optimum every solver test compares with."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "configs" / "missions"
AGENTS = ROOT / "configs" / "agents"


@pytest.fixture
def mission1():
    from planner.mission import load_mission
    return load_mission(MISSIONS / "paper_mission1.yaml")


def all_choices(problem):
    """Every allocation: one option index per brick (small problems only)."""
    return itertools.product(*(range(len(b.options)) for b in problem.bricks))


def exhaustive_optimum(problem) -> float:
    """The best objective over every allocation, each scored by the exact Evaluator."""
    from planner.timing import Evaluator
    ev = Evaluator(problem)
    return max(ev.score(c) for c in all_choices(problem))
