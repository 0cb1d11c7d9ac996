"""The example's golden file lives beside its tests, whatever pytest's rootdir is."""

from pathlib import Path

import pytest


@pytest.fixture
def cpsnav_golden_file() -> Path:
    return Path(__file__).resolve().with_name("cpsnav_golden.json")
