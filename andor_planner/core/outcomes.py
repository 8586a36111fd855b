"""What became of a report, undo or reset: accepted, or rejected with a code and a reason.

Programs match the `RejectionCode` (a stable string: it is what ``~/events`` carries in
``code``); the reason is for people and may be reworded. A rejected report changes nothing.
"""
from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import NamedTuple, Optional


class RejectionCode(enum.StrEnum):
    """Why a report, undo or reset was not accepted (the ``code`` of an event)."""

    #: The report names no node or hyper-arc of the graph (suggestions in the reason).
    UNKNOWN_NAME = 'unknown_name'
    #: The ``graph`` of the report is no scope of the loaded hierarchy.
    UNKNOWN_SCOPE = 'unknown_scope'
    #: The name is a hyper-arc reported as a node, or a node reported as a hyper-arc.
    WRONG_KIND = 'wrong_kind'
    #: The name exists in several graph instances; the report must say which (``graph``).
    AMBIGUOUS = 'ambiguous'
    #: The item cannot be done yet: a node none of whose producers is solved, a hyper-arc
    #: with unsolved children.
    NOT_FEASIBLE = 'not_feasible'
    #: A hyper-arc whose parent is already feasible or solved: another arc produced it.
    NOT_OFFERED = 'not_offered'
    ALREADY_SOLVED = 'already_solved'
    #: A node consumed by a solved arc, or a hyper-arc one of whose children was consumed.
    CONSUMED = 'consumed'
    #: The item belongs to a lower graph instance whose upper arc is not feasible.
    INACTIVE_INSTANCE = 'inactive_instance'
    UNKNOWN_AGENT = 'unknown_agent'
    #: A failure reported for a hyper-arc that is already blocked by failures.
    BLOCKED = 'blocked'
    #: The payload is not of a form the planner reads (or not a serialized String).
    MALFORMED = 'malformed'
    #: The report kind is neither node nor hyperarc.
    UNKNOWN_KIND = 'unknown_kind'
    NOTHING_TO_UNDO = 'nothing_to_undo'
    #: The journal cannot be written: the change would not survive a restart.
    JOURNAL_ERROR = 'journal_error'
    #: The node's report queue is full; nothing was applied, send it again later.
    OVERLOADED = 'overloaded'
    #: A run-time graph switch whose graph does not load (the node stays on its graph).
    GRAPH_ERROR = 'graph_error'
    #: The session has ended (its graph was switched or the node is stopping).
    SESSION_CLOSED = 'session_closed'
    #: A bug in the planner; the node log has the traceback.
    INTERNAL_ERROR = 'internal_error'


@dataclass(frozen=True, slots=True)
class Rejection:
    """Why something was not accepted: a code for programs, a reason for people."""

    code: RejectionCode
    reason: str


class Outcome(NamedTuple):
    """What became of one report item (or undo/reset). Immutable; a named tuple rather
    than a frozen dataclass because every report makes one, and a frozen dataclass's
    constructor (a guarded attribute write per field) cost 4 % of a Kitchen run."""

    accepted: bool
    action: str              # 'node', 'hyperarc', 'undo', 'reset', ...
    name: str
    scope: Optional[str]
    reason: str
    agent: Optional[str] = None
    effects: tuple[str, ...] = ()
    #: None when accepted.
    code: Optional[RejectionCode] = None

    @classmethod
    def rejected(cls, action: str, name: str, scope: Optional[str], rejection: Rejection,
                 agent: Optional[str] = None) -> 'Outcome':
        return cls(False, action, name, scope, rejection.reason, agent, (), rejection.code)

    def refused(self, rejection: Rejection) -> 'Outcome':
        """This outcome turned into a rejection (an accepted report the journal could not
        keep, say): same report, the rejection's code and reason."""
        return Outcome(False, self.action, self.name, self.scope, rejection.reason,
                       self.agent, (), rejection.code)


def excerpt(text: str, limit: int = 60) -> str:
    """The start of a text, to name a report that could not be read (never the whole of an
    unbounded value)."""
    text = text[:limit + 1].strip() if len(text) > 4 * limit else text.strip()
    return text if len(text) <= limit else text[:limit - 3] + '...'
