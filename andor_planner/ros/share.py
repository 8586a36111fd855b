"""Where the package's shipped files (graphs, config) are, whichever way it was installed.

``colcon build`` and ``pip install .`` both install ``share/andor_planner``, but only colcon
sets up the ament index for it, and ``pip install -e .`` installs no ``share/`` at all. So the
share directory is looked up in order: the ament index, ``sys.prefix/share/andor_planner``, then
the source tree this module sits in. A candidate counts only if it holds the default graph, so
a stale index entry does not hide a good fallback.
"""
from __future__ import annotations

from dataclasses import dataclass
import os
import sys

from ..core.problems import AndOrError

PACKAGE = 'andor_planner'
#: The seed document's two-leg table assembly, relative to the share directory.
DEFAULT_GRAPH = os.path.join('graphs', 'TableAssembly.txt')


class ShareNotFoundError(AndOrError, FileNotFoundError):
    """None of the places the shipped files could be holds them."""


@dataclass(frozen=True, slots=True)
class ShareDirectory:
    """The share directory and how it was found (for the start-up log)."""

    path: str
    found_by: str

    @property
    def default_graph(self) -> str:
        """The shipped default graph file."""
        return os.path.join(self.path, DEFAULT_GRAPH)


def _candidates() -> list[ShareDirectory]:
    found = []
    try:
        from ament_index_python.packages import get_package_share_directory
        found.append(ShareDirectory(get_package_share_directory(PACKAGE), 'the ament index'))
    # Not installed with ament (ImportError), AMENT_PREFIX_PATH unset (OSError: the
    # library raises EnvironmentError), or the package not in the index (LookupError).
    except (ImportError, OSError, LookupError):
        pass
    found.append(ShareDirectory(os.path.join(sys.prefix, 'share', PACKAGE), 'sys.prefix'))
    source_tree = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    found.append(ShareDirectory(source_tree, 'the source tree'))
    return found


def find_share_directory() -> ShareDirectory:
    """The first place that holds the shipped files, or raise ShareNotFoundError."""
    candidates = _candidates()
    for candidate in candidates:
        if os.path.isfile(candidate.default_graph):
            return candidate
    tried = ', '.join(f'{c.path} ({c.found_by})' for c in candidates)
    raise ShareNotFoundError(f'cannot find the shipped files of {PACKAGE} ({DEFAULT_GRAPH}); '
                             f'tried {tried}. Reinstall the package or set graph_file.')


def default_graph_path() -> str:
    """The shipped table-assembly example, used when no graph file is given."""
    return find_share_directory().default_graph
