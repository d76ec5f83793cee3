"""Fixtures of the mock Baxter tests; shared scenario helpers live in ``sim_scenarios``."""

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))      # for ``import sim_scenarios``

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
YAML = os.path.join(REPO, "config", "mock_baxter.yaml")


@pytest.fixture
def yaml_path():
    return YAML
