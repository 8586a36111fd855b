"""Client policies: which offered item a simulated client reports next.

`cheapest` is the policy of the golden traces (SPEC 8): least cost, nodes before arcs on
ties, then the feasible list's order (file order). The command line's simulator, the
benchmarks and the tests all use these, so their runs are comparable step for step.
"""
from __future__ import annotations

import random
from typing import Optional, Sequence

from .items import Item, NODE, Number

Offer = tuple[Item, Optional[Number]]


def cheapest(feasible: Sequence[Offer]) -> Optional[Offer]:
    """The least-cost offer (nodes first on ties, then list order); None when no offered
    item is part of a remaining solution."""
    best: Optional[Offer] = None
    best_cost = None
    # The key is (cost, kind is not a node), compared without building it: this runs over
    # every offer before every report.
    for offer in feasible:
        cost = offer[1]
        if cost is None:
            continue
        if best is None or cost < best_cost or (
                cost == best_cost and best[0].kind != NODE and offer[0].kind == NODE):
            best, best_cost = offer, cost
    return best


def random_offer(feasible: Sequence[Offer], rng: random.Random) -> Optional[Offer]:
    """Any offered item, solution or not (a client that explores)."""
    return rng.choice(feasible) if feasible else None


POLICIES = {'cheapest': lambda feasible, rng: cheapest(feasible),
            'random': random_offer}
