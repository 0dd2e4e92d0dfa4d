"""Shared test fixtures: paths of the shipped configs and a mission loader."""

from __future__ import annotations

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
