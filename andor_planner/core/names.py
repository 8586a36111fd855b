"""Which item a report means: names and scopes resolved against the loaded hierarchy, with
"did you mean" suggestions and the candidates when a name is ambiguous.

A report may give a scope (``graph``); without one, a name offered in exactly one instance
means that one, then a name of the top graph, then a name that exists only once.
"""
from __future__ import annotations

import bisect
import difflib
from typing import Callable, Union

from .graph import TaskGraph
from .items import NODE
from .outcomes import Rejection, RejectionCode as Code

#: "Did you mean" compares with this many names on each side of the unknown one in sorted
#: order (typos late in a name keep its prefix), so even a flood of unknown names on a big
#: graph gets each rejection in well under a millisecond.
SUGGESTION_WINDOW = 12
#: At most this many candidates are listed for an ambiguous name.
CANDIDATES_LISTED = 8
_WHICH = '; say which with {"name": ..., "graph": ...}'


def suggest(name: str, known: Union[list[str], tuple[str, ...]]) -> str:
    """``; did you mean 'x'?`` for the closest of the sorted names `known`, or ''."""
    if len(name) > 100 or not known:
        return ''
    at = bisect.bisect_left(known, name)
    near = list(known[max(0, at - SUGGESTION_WINDOW):at + SUGGESTION_WINDOW])
    if len(known) > 2 * SUGGESTION_WINDOW:
        # Also names of the same length near the start: a typo in the first letters.
        near += [k for k in known[:SUGGESTION_WINDOW * 4] if len(k) == len(name)]
    close = difflib.get_close_matches(name, dict.fromkeys(near), n=3)
    return ('; did you mean ' + ' or '.join(repr(c) for c in close) + '?') if close else ''


class NameResolver:
    """Resolves report names for one loaded graph (the sorted name lists are built once,
    on the first unknown name)."""

    def __init__(self, graph: TaskGraph):
        self.graph = graph
        self._sorted: dict[str, tuple[str, ...]] = {}

    def resolve(self, kind: str, name: str, scope: Union[str, None],
                offered: Callable[[int], bool]) -> Union[int, Rejection]:
        """The id of the item a report means, or why it cannot be found. `offered` tells
        whether an item of this kind is offered now (it settles unscoped names)."""
        if scope is not None:
            return self._in_scope(kind, name, scope)
        g = self.graph
        by_name = g.nodes_by_name if kind == NODE else g.arcs_by_name
        candidates = by_name.get(name, [])
        live = [i for i in candidates if offered(i)]
        if len(live) == 1:
            return live[0]
        if len(live) > 1:
            return Rejection(Code.AMBIGUOUS, f'ambiguous {_what(kind)} name {name!r}: '
                             f'offered in {self._scopes(kind, live)}{_WHICH}')
        top = (g.node_index if kind == NODE else g.arc_index).get((g.top.scope, name))
        if top is not None:
            return top
        if len(candidates) == 1:
            return candidates[0]
        if candidates:
            more = ' ...' if len(candidates) > CANDIDATES_LISTED else ''
            return Rejection(Code.AMBIGUOUS, f'ambiguous {_what(kind)} name {name!r}: it '
                             f'exists in {self._scopes(kind, candidates)}{more}{_WHICH}')
        return self._unknown(kind, name)

    def _in_scope(self, kind: str, name: str, scope: str) -> Union[int, Rejection]:
        g = self.graph
        found = (g.node_index if kind == NODE else g.arc_index).get((scope, name))
        if found is not None:
            return found
        scopes = self._sorted_names('scope')
        if scope not in g.instance_by_scope:
            return Rejection(Code.UNKNOWN_SCOPE, f'unknown graph scope {scope!r}'
                             + suggest(scope, scopes))
        return Rejection(Code.UNKNOWN_NAME, f'unknown {_what(kind)} {name!r} in graph '
                         f'{scope}' + suggest(name, self._sorted_names(kind)))

    def _unknown(self, kind: str, name: str) -> Rejection:
        g = self.graph
        other = g.arcs_by_name if kind == NODE else g.nodes_by_name
        if name in other:
            other_kind = 'hyper-arc' if kind == NODE else 'node'
            return Rejection(Code.WRONG_KIND, f'unknown {_what(kind)} {name!r}: there is a '
                             f'{other_kind} of that name; report it as a {other_kind}')
        return Rejection(Code.UNKNOWN_NAME, f'unknown {_what(kind)} {name!r}'
                         + suggest(name, self._sorted_names(kind)))

    def _scopes(self, kind: str, items: list[int]) -> str:
        scope_of = self.graph.scope_of_node if kind == NODE else self.graph.scope_of_arc
        return ', '.join(scope_of(i) for i in items[:CANDIDATES_LISTED])

    def _sorted_names(self, what: str) -> tuple[str, ...]:
        names = self._sorted.get(what)
        if names is None:
            g = self.graph
            source = (g.instance_by_scope if what == 'scope' else
                      g.nodes_by_name if what == NODE else g.arcs_by_name)
            names = self._sorted[what] = tuple(sorted(source))
        return names


def _what(kind: str) -> str:
    return 'node' if kind == NODE else 'hyper-arc'
