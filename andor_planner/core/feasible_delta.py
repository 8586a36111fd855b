"""The feasible document written item by item, and the deltas between two of them.

On a big graph the feasible document is large (about 700 KB at 10 000 legs) while a report
changes a few of its items. `FeasibleWriter` keeps the JSON text of every item it has
written, so a new document costs a join plus the items it has not seen, and it says what
changed since the document before: a delta (schema ``andor_planner/feasible_delta/1``) that
`apply_delta` turns, with the document it was computed from, into the next document.

A delta names items by kind, graph and name, and gives each item's cost as its ``regret``:
how much more than the run's ``remaining_cost`` the best solution containing the item costs
(``cost = remaining_cost + regret``; null when either is null). Solving a step of the best
plan lowers the remaining cost and so the cost of almost every item, but leaves their
regrets alone, so the delta stays small.
"""
from __future__ import annotations

from itertools import chain, repeat
import json
from operator import itemgetter, sub
from typing import Optional

from .costs import cost_json
from .documents import dumps, SCHEMA_FEASIBLE, status_fields
from .items import HYPERARC, Item, Number
from .view import PlannerView

SCHEMA_FEASIBLE_DELTA = 'andor_planner/feasible_delta/1'
#: What a delta says of the run besides its items: the status fields of ~/feasible.
STATUS_KEYS = ('graph', 'revision', 'solved', 'dead_end', 'dead_end_reason', 'stuck',
               'remaining_cost', 'progress', 'human_needed', 'blocked', 'agents')
#: Distinct cost texts kept (costs fall as a run goes on: the cache would grow).
_COST_TEXTS_KEPT = 100000
_first, _second = itemgetter(0), itemgetter(1)


_string = json.JSONEncoder(ensure_ascii=False).encode


def _number_text(value: Optional[Number]) -> str:
    if type(value) is int:      # noqa: E721 - the common case, and bool is no cost
        return str(value)
    return dumps(cost_json(value))


class FeasibleWriter:
    """Writes one run's feasible documents (`text`) and the deltas between them (`delta`).

    Both are JSON text: `text(summary)` is ``dumps(feasible_document(planner))`` with the
    plan summary given, built from cached item texts. The writer follows one planner (a new
    run, or a graph switch, takes a new writer).
    """

    def __init__(self, planner: PlannerView):
        self.planner = planner
        # Per offered item, by identity: the JSON text before and after its cost, and the
        # item itself (held, so no other object can take its id while the entry lives).
        self._known: dict[int, tuple[str, str, Item]] = {}
        self._cost_texts: dict[Optional[Number], str] = {}
        self._names: dict[str, str] = {}        # scope -> its JSON string
        # The last document written, and the one before it (the base of `delta`).
        self._costs: list[Optional[Number]] = []
        self._ids: list[int] = []
        self._regrets: Optional[dict[int, Optional[Number]]] = None
        self._remaining: Optional[Number] = None
        self._revision: Optional[int] = None
        self._status: dict = {}
        self._previous: tuple = (None, [], [], None, None)

    def _learn(self, item: Item) -> tuple[str, str, Item]:
        """The texts around an item's cost: `item_json`'s fields, in its order (a test
        holds the two to the same text), with each name written once per run."""
        planner, names = self.planner, self._names
        scope = names.get(item.scope) or self._name(item.scope)
        head = f',{{"kind":"{item.kind}","graph":{scope},"name":{_string(item.name)},"cost":'
        if item.kind == HYPERARC:
            graph = planner.graph
            arc = graph.arcs[item.id]
            nodes = graph.nodes
            children = ','.join(_string(nodes[c].name) for c in arc.children)
            tail = (f',"agent":{_string(planner.arc_agent[item.id])},'
                    f'"parent":{_string(nodes[arc.parent].name)},"children":[{children}]}}')
        else:
            tail = '}'
        known = self._known[id(item)] = (head, tail, item)
        return known

    def _name(self, text: str) -> str:
        written = self._names[text] = _string(text)
        return written

    def _cost_text(self, cost: Optional[Number]) -> str:
        if len(self._cost_texts) > _COST_TEXTS_KEPT:
            self._cost_texts.clear()
        text = self._cost_texts[cost] = _number_text(cost)
        return text

    def text(self, summary: dict) -> str:
        """The feasible document of the planner's current state, as JSON text; remembers
        it as the base of the next `delta`."""
        planner = self.planner
        offers = planner.feasible()
        status = status_fields(planner, summary)
        # Item by item in C (map, zip, join): a Python loop over 10 000 offers costs more
        # than the rest of a report.
        items = list(map(_first, offers))
        costs = list(map(_second, offers))
        ids = list(map(id, items))
        parts = list(map(self._known.get, ids))
        if None in parts:
            parts = [p or self._learn(item) for p, item in zip(parts, items)]
        texts = list(map(self._cost_texts.get, costs))
        if None in texts:
            texts = [t or self._cost_text(c) for t, c in zip(texts, costs)]
        self._previous = (self._revision, self._ids, self._costs, self._remaining,
                          self._regrets)
        self._revision, self._status, self._ids = planner.revision, status, ids
        self._costs, self._regrets = costs, None
        self._remaining = planner.remaining_cost
        body = ''.join(chain.from_iterable(zip(map(_first, parts), texts, map(_second, parts))))
        return (dumps({'schema': SCHEMA_FEASIBLE, **status})[:-1] + ',"feasible":['
                + body[1:] + ']}')

    def _regrets_now(self) -> dict[int, Optional[Number]]:
        """Item identity -> regret, for the last document (computed once, when asked)."""
        if self._regrets is None:
            self._regrets = _regrets(self._ids, self._costs, self._remaining)
        return self._regrets

    def _ref(self, key: int) -> str:
        item = self._known[key][2]
        return dumps({'kind': item.kind, 'graph': item.scope, 'name': item.name})

    def delta(self, full: bool = False) -> str:
        """What changed from the document before the last `text` to the last one, as JSON
        text; `full` (or no document before): every item added, ``base_revision`` null (the
        delta replaces whatever a client had). Only the base's regrets must be known: a
        writer asked for deltas after every document computes each document's once."""
        base_revision, base_ids, base_costs, base_remaining, base = self._previous
        new = self._regrets_now()
        if full or base_revision is None:
            base_revision, base = None, {}
        elif base is None:
            base = _regrets(base_ids, base_costs, base_remaining)
        status = {'schema': SCHEMA_FEASIBLE_DELTA, 'base_revision': base_revision,
                  **self._status}
        gone = base.keys() - new.keys()
        removed = [key for key in base if key in gone]
        changed = [key for key, _ in new.items() - base.items() if key in base]
        added = new.keys() - base.keys()
        if changed or added:
            position = dict(zip(self._ids, range(len(self._ids))))
            changed.sort(key=position.__getitem__)
        pieces = [dumps(status)[:-1], ',"removed":[', ','.join(map(self._ref, removed)),
                  '],"added":[']
        if added:
            cost_text = self._cost_texts.get
            entries = []
            for index in sorted(position[key] for key in added):
                key = self._ids[index]
                head, tail, _ = self._known[key]
                entries.append(f'{{"index":{index},"regret":{_number_text(new[key])},'
                               f'"item":{head[1:]}{cost_text(self._costs[index])}{tail}}}')
            pieces.append(','.join(entries))
        pieces.append('],"changed":[')
        pieces.append(','.join(f'{self._ref(k)[:-1]},"regret":{_number_text(new[k])}}}'
                               for k in changed))
        pieces.append(']}')
        return ''.join(pieces)


def _regrets(ids: list[int], costs: list[Optional[Number]], remaining: Optional[Number]
             ) -> dict[int, Optional[Number]]:
    if remaining is None:
        regrets: list[Optional[Number]] = [None] * len(costs)
    elif None in costs:
        regrets = [None if c is None else c - remaining for c in costs]
    else:
        regrets = list(map(sub, costs, repeat(remaining)))
    return dict(zip(ids, regrets))


def apply_delta(document: dict, delta: dict) -> dict:
    """The feasible document `delta` leads to from `document` (a new dict; `document` is
    left alone). Raises ValueError when the delta does not follow this document: take the
    latched ~/feasible again then."""
    if delta.get('schema') != SCHEMA_FEASIBLE_DELTA:
        raise ValueError(f'not a feasible delta: schema {delta.get("schema")!r}')
    base = delta['base_revision']
    if base is None:
        items: list[dict] = []
    elif base != document.get('revision'):
        raise ValueError(f'delta from revision {base}, document at {document.get("revision")}')
    else:
        gone = {(r['kind'], r['graph'], r['name']) for r in delta['removed']}
        items = [dict(item) for item in document['feasible']
                 if (item['kind'], item['graph'], item['name']) not in gone]
    remaining = delta['remaining_cost']
    regret = {(c['kind'], c['graph'], c['name']): c['regret'] for c in delta['changed']}
    for entry in delta['added']:
        item = entry['item']
        items.insert(entry['index'], dict(item))
        regret[(item['kind'], item['graph'], item['name'])] = entry['regret']
    old_remaining = document.get('remaining_cost') if base is not None else remaining
    for item in items:
        key = (item['kind'], item['graph'], item['name'])
        if key in regret:
            value = regret[key]
        elif item['cost'] is None or old_remaining is None:
            value = None
        else:
            value = item['cost'] - old_remaining
        item['cost'] = None if value is None or remaining is None else remaining + value
    out = {'schema': SCHEMA_FEASIBLE}
    out.update((key, json.loads(json.dumps(delta[key]))) for key in STATUS_KEYS)
    out['feasible'] = items
    return out
