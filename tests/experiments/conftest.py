"""Fixtures of the experiment-tooling tests: experiments/ is a folder of scripts, not a package."""

from __future__ import annotations

import sys
from pathlib import Path

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
sys.path.insert(0, str(EXPERIMENTS))
