"""Problems found in graph files, and the root of the package's exceptions.

Every error the package raises for a user to act on derives from `AndOrError`: here
`GraphLoadError`, `ReportFormatError` and `JournalError`; elsewhere, each under it,
`journal.JournalDamaged` and `journal.JournalLocked`, `agents.AgentsFileError`,
`file_access.FileRefused`, and in the ROS face `parameters.PlannerConfigError`,
`process.RosArgumentsError` and `share.ShareNotFoundError`. A face catches `AndOrError`
and prints the message; anything else is a bug, with its traceback.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import re
from typing import Iterable

ERROR = 'error'
WARNING = 'warning'


#: Private-use characters around a word of a graph file in a problem's message (`word`):
#: never in a message otherwise (the loader refuses them in names: they are unprintable).
_WORD_START, _WORD_END = '\ue000', '\ue001'
_WORD = re.compile(f'{_WORD_START}[^{_WORD_END}]*{_WORD_END}')
#: What stands for a word of the file where a message must not quote it.
HIDDEN_WORD = '\u2026'


def word(text: object, quote: bool = True, limit: int = 40) -> str:
    """A word of a graph file (a name, a cost, a count, a lower file's name) for a
    problem's message: quoted and cut short (`quoted`), or as it is (`quote` False), and
    marked, so that `Problem.without_words` can leave it out."""
    shown = quoted(str(text), limit) if quote else str(text)
    return f'{_WORD_START}{shown}{_WORD_END}'


@dataclass(frozen=True, slots=True)
class Problem:
    """One defect of a graph file, located at file:line:column (1-based; 0 = whole file).

    `message` quotes the words of the file it is about (made with `word`), for the one who
    runs `andor validate` on their own files; `without_words()` is the same problem with
    each of them replaced by "…": what the planner node says (parameter replies,
    ``graph_refused``, its log), so that no word of a file that did not load reaches
    anyone who could only name the file."""

    severity: str
    file: str
    line: int
    column: int
    message: str
    hidden: str = field(default='', compare=False, repr=False)

    def __post_init__(self) -> None:
        if _WORD_START in self.message:
            object.__setattr__(self, 'hidden', _WORD.sub(HIDDEN_WORD, self.message))
            object.__setattr__(self, 'message', self.message.replace(_WORD_START, '')
                               .replace(_WORD_END, ''))
        elif not self.hidden:
            object.__setattr__(self, 'hidden', self.message)

    @property
    def is_error(self) -> bool:
        return self.severity == ERROR

    def _where(self) -> str:
        return self.file + (f':{self.line}:{self.column}' if self.line else '')

    def __str__(self) -> str:
        return f'{self._where()}: {self.severity}: {self.message}'

    def without_words(self) -> str:
        """``file:line:column: error: message`` quoting no word of the file."""
        return f'{self._where()}: {self.severity}: {self.hidden}'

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
