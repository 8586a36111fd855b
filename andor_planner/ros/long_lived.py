"""What a run loads lives as long as the run: keep it out of the garbage collector's sight.

At 10 000 legs the loaded graph and planner are 250 000 objects, and every full collection
walks them all again (190 ms, in the middle of a report). `gc.freeze` moves everything
alive now into a generation the collector never looks at. Only the owner of the process's
collector may do that (the node started by `main`; not a node in someone else's process).
No ROS here.
"""
from __future__ import annotations

import gc
from typing import Optional


class LongLivedFreezer:
    """Freezes the objects of the run in use; a new run (a graph switch) has the old run's
    collected first."""

    def __init__(self) -> None:
        self._frozen: Optional[object] = None

    def hold(self, run: object) -> None:
        """Freeze what is alive now, `run` (the session) with it, unless `run` is the one
        frozen already: then this costs nothing, so the worker may call it after every
        batch."""
        if run is self._frozen:
            return
        if self._frozen is not None:
            gc.unfreeze()
            self._frozen = None
            gc.collect()
        gc.freeze()
        self._frozen = run
