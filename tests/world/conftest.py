"""Shared fixtures for world tests: tiny settings so each test runs in seconds."""

from __future__ import annotations

import pytest

import toolsense  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from toolsense.world import default_catalogue, world_preset


@pytest.fixture(scope="session")
def catalogue():
    return default_catalogue()


@pytest.fixture(scope="session")
def tiny():
    return world_preset("tiny")
