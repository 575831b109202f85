"""Where the repository's data lives: the one home of every path the code reads or writes.

``static/`` holds the robot and scene models, sensor layouts, task presets and calibrations;
``docs/`` the generated results. Everything else names its files relative to these.
"""
from __future__ import annotations

from pathlib import Path

REPO_DIR = Path(__file__).resolve().parents[2]
STATIC_DIR = REPO_DIR / "static"
DOCS_DIR = REPO_DIR / "docs"
