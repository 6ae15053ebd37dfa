"""Test helpers shared by several test files."""

from __future__ import annotations

import pytest


@pytest.fixture
def scenario_file(tmp_path):
    """``scenario_file(name, yaml_text)``: a scenario file in ``tmp_path`` (its stem is the scenario's name)."""

    def write(name: str, text: str):
        path = tmp_path / f"{name}.yaml"
        path.write_text(text)
        return path

    return write


@pytest.fixture
def short(scenario_file):
    """The paper's default scenario cut to a 20 s time limit (named ``short``)."""
    return scenario_file("short", "time_limit: 20\n")
