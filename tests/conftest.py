"""Shared fixtures: the real meshes (skipped when absent) and procedural ones."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def models_dir() -> Path:
    """The folder of shared real meshes: $SDEFORM_MODELS or ../shared/models."""
    return Path(os.environ.get("SDEFORM_MODELS", REPO.parent / "shared" / "models"))


def model_path(name: str) -> Path:
    """Path of a shared model, or skip the test with a reason if it is absent."""
    path = models_dir() / name
    if not path.exists():
        pytest.skip(f"shared model {name} not found in {models_dir()} (set SDEFORM_MODELS)")
    return path


@pytest.fixture
def models():
    return model_path
