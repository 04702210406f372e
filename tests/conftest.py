"""Fixtures shared by the test modules."""

from __future__ import annotations

import pytest

from polytope import memory


@pytest.fixture
def limit():
    """Set the memory limit for one test (``limit("10MB")``), restored afterwards."""
    try:
        yield memory.set_limit
    finally:
        memory.set_limit(None)
