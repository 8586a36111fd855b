"""Fixtures of the core tests (helpers to import live in planner_snapshots.py)."""
from __future__ import annotations

from typing import Callable

import pytest

from planner_snapshots import write_file


@pytest.fixture
def write_graph(tmp_path) -> Callable[..., str]:
    """``write_graph('Name.txt', text)`` writes a graph file into tmp_path."""
    def write(name: str, text: str) -> str:
        return write_file(tmp_path, name, text)
    return write
