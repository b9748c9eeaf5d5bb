"""Shared fixtures."""

from __future__ import annotations

import pytest

from ehb.params import PlantParams


@pytest.fixture(scope="session")
def params() -> PlantParams:
    return PlantParams()
