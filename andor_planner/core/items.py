"""What the planner talks about: item kinds, node states, and items as clients see them."""
from __future__ import annotations

from dataclasses import dataclass, fields
import enum
from typing import NamedTuple, Optional, Union

from .graph_file import Cost

#: A cost: exact (int or Fraction), or infinity where no remaining solution exists.
Number = Union[Cost, float]
INF = float('inf')


def slot_setters(record_class: type) -> tuple:
    """The setters of a slotted dataclass's fields, in its constructor's order. Paths that
    make many records (loading, the items a run offers) make them with object.__new__ and
    one setter call per field: a frozen dataclass's __init__ sets each field through a
    guarded object.__setattr__, twice the time for the same record."""
    return tuple(record_class.__dict__[f.name].__set__ for f in fields(record_class))


class ItemKind(enum.StrEnum):
    """What a report names: a node (a state) or a hyper-arc (an action)."""

    NODE = 'node'
    HYPERARC = 'hyperarc'


NODE, HYPERARC = ItemKind.NODE, ItemKind.HYPERARC


class Status(enum.IntEnum):
    """The state of a node in a run."""

    OPEN = 0         # not produced yet
    FEASIBLE = 1     # produced (a leaf, or an arc producing it is solved): can be confirmed
    SOLVED = 2       # confirmed


OPEN, FEASIBLE, SOLVED = Status.OPEN, Status.FEASIBLE, Status.SOLVED


class LowerLeaves(enum.StrEnum):
    """What happens to the leaves of a lower graph instance when it becomes active."""

    AUTO = 'auto'        # solved at once: they stand for the upper arc's children
    REPORT = 'report'    # the client reports them again (the original's behaviour)


LOWER_LEAVES_MODES = tuple(mode.value for mode in LowerLeaves)


@dataclass(frozen=True, slots=True)
class Item:
    """A node or hyper-arc of one graph instance, as clients see it."""

    kind: ItemKind
    id: int
    scope: str
    name: str

    @property
    def scoped_name(self) -> str:
        """``scope:name``, the form ``next_action`` carries."""
        return f'{self.scope}:{self.name}'


class PlanStep(NamedTuple):
    """One step of the plan: an item to report, with its own cost and agent."""

    kind: ItemKind
    id: int
    scope: str
    name: str
    cost: Cost
    agent: Optional[str]
    feasible: bool
