"""Shared test set-up: one torch thread (two collapse when the other core is busy), paths to the real
fixtures in ../shared, and small synthetic datasets rendered once per session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[1]
REAL_FIXTURES = REPO.parent / "shared" / "fixtures" / "real"


@pytest.fixture(scope="session")
def real_fixtures() -> Path:
    """``../shared/fixtures/real`` (skips the test with a reason when it is absent)."""
    if not REAL_FIXTURES.is_dir():
        pytest.skip(f"real fixtures not found at {REAL_FIXTURES} (they live beside the repository in shared/)")
    return REAL_FIXTURES


@pytest.fixture(autouse=True)
def _isolated_home(tmp_path_factory, monkeypatch):
    """Tools such as evo and matplotlib write settings under $HOME: point it at a temporary folder."""
    monkeypatch.setenv("HOME", str(tmp_path_factory.getbasetemp() / "home"))
