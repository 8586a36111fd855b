"""Bounds on what the dashboard keeps and sends: an event, and the state document.

On a huge graph one report can make a huge event (its effects list every item it made
feasible), and the state holds up to 100 events beside the planner's lists: without a bound
one push to every page could be many megabytes. An event above `MAX_EVENT_BYTES` is
summarised (what a person and a script match on is kept: action, code, accepted, name; the
reason is cut and the lists dropped, `truncated` says so); the state is cut, lists first,
until it fits in `MAX_STATE_BYTES`.
"""
from __future__ import annotations

import json
from typing import Any, Optional

#: An event is kept whole up to this size (as JSON).
MAX_EVENT_BYTES = 8 * 1024
#: The state document (GET /api/state, each WebSocket push) at most.
MAX_STATE_BYTES = 2 * 1024 * 1024
#: The events the state carries (the newest).
STATE_EVENTS = 100
#: A list of the state (feasible items, blocked arcs, plan steps) carries at most this many
#: items to begin with; fewer when the state is still too large.
MAX_LIST_ITEMS = 2000
_TEXT = 500
#: An event's fields kept whole in a summary: what scripts and pages match on.
_KEPT = ('schema', 'source', 'action', 'code', 'accepted', 'revision', 'received_at',
         'success')
_CUT = ('name', 'graph', 'agent', 'reason')


def _size(doc: Any) -> int:
    return len(json.dumps(doc, ensure_ascii=False).encode())


def _cut_text(value: Any, limit: int = _TEXT) -> Any:
    if isinstance(value, str) and len(value) > limit:
        return value[:limit - 3] + '...'
    return value


def summarise_event(event: dict, limit: int = MAX_EVENT_BYTES) -> dict:
    """The event itself when it is at most `limit` bytes of JSON, else a summary: its
    action, code, accepted, revision and name (cut, as its graph, agent and reason are, at
    500 characters), the number of items of each list it had, and ``"truncated": true``."""
    if _size(event) <= limit:
        return event
    summary: dict = {key: event[key] for key in _KEPT if key in event}
    for key in _CUT:
        if key in event:
            summary[key] = _cut_text(event[key])
    for key, value in event.items():
        if key in summary:
            continue
        if isinstance(value, (list, dict)):
            summary[f'{key}_count'] = len(value)
        elif isinstance(value, (bool, int, float)) or value is None:
            summary[key] = value
    summary['truncated'] = True
    return summary


def _cut_list(doc: Optional[dict], key: str, cap: int, cut: dict) -> Optional[dict]:
    if not isinstance(doc, dict) or not isinstance(doc.get(key), list) or \
            len(doc[key]) <= cap:
        return doc
    cut[key] = len(doc[key])
    return {**doc, key: doc[key][:cap]}


def bounded_state(state: dict, limit: int = MAX_STATE_BYTES) -> str:
    """The state document as JSON of at most `limit` bytes, as far as it can be: the lists
    (feasible, blocked, plan steps, events) cut ever shorter until it fits; a cut state
    says what it cut in ``"truncated": {"<list>": <its full length>}``."""
    text = json.dumps(state, ensure_ascii=False)
    if len(text.encode()) <= limit:
        return text
    cap = MAX_LIST_ITEMS
    while True:
        cut: dict = {}
        doc = dict(state)
        feasible = _cut_list(state.get('feasible'), 'feasible', cap, cut)
        doc['feasible'] = _cut_list(feasible, 'blocked', cap, cut)
        doc['plan'] = _cut_list(state.get('plan'), 'steps', cap, cut)
        events = state.get('events') or []
        if len(events) > cap:
            cut['events'] = len(events)
            doc['events'] = events[-cap:] if cap else []
        doc['truncated'] = cut
        text = json.dumps(doc, ensure_ascii=False)
        if len(text.encode()) <= limit or cap == 0:
            return text
        cap //= 4
