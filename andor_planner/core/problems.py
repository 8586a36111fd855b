"""Problems found in graph files, and the root of the package's exceptions.

Every error the package raises for a user to act on derives from `AndOrError`: here
`GraphLoadError`, `ReportFormatError` and `JournalError`; elsewhere, each under it,
`journal.JournalDamaged` and `journal.JournalLocked`, `agents.AgentsFileError`,
`file_access.FileRefused`, and in the ROS face `parameters.PlannerConfigError`,
`process.RosArgumentsError` and `share.ShareNotFoundError`. A face catches `AndOrError`
and prints the message; anything else is a bug, with its traceback.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

ERROR = 'error'
WARNING = 'warning'


@dataclass(frozen=True, slots=True)
class Problem:
    """One defect of a graph file, located at file:line:column (1-based; 0 = whole file)."""

    severity: str
    file: str
    line: int
    column: int
    message: str

    @property
    def is_error(self) -> bool:
        return self.severity == ERROR

    def __str__(self) -> str:
        where = self.file
        if self.line:
            where += f':{self.line}:{self.column}'
        return f'{where}: {self.severity}: {self.message}'

    def as_dict(self) -> dict:
        return {
            'file': self.file,
            'line': self.line,
            'column': self.column,
            'severity': self.severity,
            'message': self.message,
        }


def quoted(text: str, limit: int = 40) -> str:
    """A token for a message: quoted, and cut short when long (a message names the
    offending token, never an unbounded value)."""
    return repr(text if len(text) <= limit else text[:limit - 3] + '...')


class AndOrError(Exception):
    """Base class of the errors the planning core raises on purpose."""


class GraphLoadError(AndOrError):
    """A graph (or one of its lower-level graphs) has errors; nothing was loaded."""

    def __init__(self, problems: Iterable[Problem]):
        self.problems = tuple(problems)
        errors = [p for p in self.problems if p.is_error]
        lines = '\n'.join(str(p) for p in errors)
        super().__init__(f'{len(errors)} error(s) in the graph files:\n{lines}')


class ReportFormatError(AndOrError):
    """A report payload (topic message, CLI argument) is not of a form the planner reads."""


class JournalError(AndOrError):
    """A journal file cannot be read, written or does not belong to the loaded graph."""
