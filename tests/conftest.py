"""Fixtures for every test folder."""

from __future__ import annotations

import pytest


@pytest.fixture
def saved_figures():
    """{png name: what the figure drew (tests/figures.describe)} for every figure saved during the test."""
    from tests.figures import record_figures

    sink: dict = {}
    undo = record_figures(sink)
    yield sink
    undo()
