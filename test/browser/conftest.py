"""Fixtures of the dashboard tests (the helpers are in dashboard_harness.py; nothing may
``from conftest import``: test/ros has a conftest.py too)."""
from __future__ import annotations

import os
import sys
from typing import Iterator

import pytest

from dashboard_harness import ARTEFACTS_ENV, Cell


@pytest.fixture
def cell(tmp_path) -> Iterator[Cell]:
    """A planner, a dashboard and a watcher for one test; all stopped after it."""
    started = Cell(tmp_path)
    yield started
    started.close()


@pytest.fixture(scope='session')
def artefacts(tmp_path_factory) -> str:
    """Where the browser tests write their screenshots: $ANDOR_TEST_ARTEFACTS, else a
    temporary folder (its path is printed)."""
    folder = os.environ.get(ARTEFACTS_ENV) or str(tmp_path_factory.mktemp('artefacts'))
    sys.stderr.write(f'\nbrowser test artefacts: {folder}\n')
    return folder
