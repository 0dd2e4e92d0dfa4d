"""Where mortar's shipped configs live (a checkout installed with `pip install -e .`)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
MISSIONS = CONFIGS / "missions"
AGENTS = CONFIGS / "agents"
DEFAULT_MISSION = MISSIONS / "paper_mission1.yaml"
