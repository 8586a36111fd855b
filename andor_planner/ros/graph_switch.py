"""Run-time graph switches: loaded on a thread of their own, applied in one step.

Loading a large graph takes seconds (a 30 000-leg hierarchical table: about 13 s on the
development machine), and a set-parameters callback runs on the node's executor: loading
there would leave reports, services and diagnostics unanswered all that time, and a
graph file that is a named pipe would block it for good. So a ``graph_file`` change goes
in three steps:

1. the set-parameters callback makes only the checks that cost nothing (`request`): the
   file is there and is a regular file within the size limit (looked at, never opened),
   and no other switch is loading. Refused: the reply says why, nothing changes.
   Accepted: the parameter takes the new value and the reply comes at once;
2. a thread of its own loads the graph and builds its planner (`Session.planner_for`),
   while the node goes on answering on the old graph;
3. the node switches under its session lock, in one step (`Session.switch_graph`: the
   journal has the switch before anything is published), and says ``graph_switched`` on
   ~/events. A graph that does not load is a ``graph_refused`` event with its problems,
   and the parameter is put back to the graph the node is still on.

One switch at a time: a change asked for while one loads is refused with the reason (the
reply says which graph is loading), never queued behind it nor dropped unanswered.

No ROS here: the node hands `GraphSwitch` what to call when a load ends.
"""
from __future__ import annotations

from dataclasses import dataclass
import os
import stat
import threading
import time
import traceback
from typing import Callable, Optional

from ..core.file_access import not_regular
from ..core.graph import TaskGraph
from ..core.graph_file import MAX_FILE_BYTES
from ..core.outcomes import Outcome, Rejection, RejectionCode
from ..core.planner import Planner
from .parameters import graph_path, LoadedGraph, PlannerConfigError

#: The `source` of the events that say the graph was switched, or that a switch failed.
GRAPH_SWITCH_SOURCE = 'graph_file'
#: The `action` of those events.
GRAPH_SWITCHED = 'graph_switched'
GRAPH_REFUSED = 'graph_refused'
#: Why a loaded graph was not switched to: the problems, and the code of the refusal.
Refusal = tuple[list[str], RejectionCode]
#: Problems a refused switch names (on ~/events and in the log); the others are counted.
PROBLEMS_TOLD = 20


@dataclass(frozen=True, slots=True)
class SwitchRequest:
    """A ``graph_file`` change that is loading."""

    value: str          # the parameter value asked for
    path: str           # the file it names
    previous: str       # the value graph_file is put back to if the switch fails
    keeping: str        # the file of the graph in use meanwhile
    started: float      # time.monotonic() when it was accepted


class GraphSwitch:
    """The node's run-time graph switch, one at a time, loaded off the executor.

    `request` (from the set-parameters callback) checks and reserves; `start` (from the
    post-set callback, once the parameter has its new value) starts the loader thread.
    That thread calls `load(value)` (`parameters.load_task_graph` with the node's
    allow_lower_outside), `prepare(graph)` for the planner, then `apply(request, loaded,
    planner)`, which switches and returns None, or returns why it could not (problems and
    a code); then, or when the graph does not load, the switch logs why and calls
    `refuse(request, event)` with the ``graph_refused`` event to announce.
    The node ends a refused switch with `finished()` once it has put the parameter back
    (`putting_back(value)` lets that change through the callbacks).
    """

    def __init__(self, load: Callable[[str], LoadedGraph],
                 prepare: Callable[[TaskGraph], Planner],
                 apply: Callable[[SwitchRequest, LoadedGraph, Planner], Optional[Refusal]],
                 refuse: Callable[[SwitchRequest, Outcome], None],
                 log: Callable[[str], None]):
        self._load_graph, self._prepare = load, prepare
        self._apply, self._refuse = apply, refuse
        self._log = log
        self._lock = threading.Lock()
        self._request: Optional[SwitchRequest] = None
        self._putting_back = False
        self._stopping = False

    @property
    def loading(self) -> Optional[SwitchRequest]:
        """The switch under way (loading, or being put back), if any."""
        return self._request

    def request(self, value: str, previous: str, keeping: str) -> Optional[str]:
        """Reserve a switch to the graph `value` names (`previous`: graph_file's value,
        `keeping`: the file of the graph in use); None when accepted, else why not (a
        sentence for the parameter reply: nothing of the file is read)."""
        with self._lock:
            busy = self._request
            if busy is not None:
                return (f'a switch to {busy.path} is still loading (for '
                        f'{time.monotonic() - busy.started:.0f} s); set graph_file again '
                        'once ~/events says graph_switched or graph_refused')
            try:
                path, _ = graph_path(value)
            except PlannerConfigError as err:
                return str(err)
            refusal = cannot_be_a_graph_file(path)
            if refusal is not None:
                return refusal
            self._request = SwitchRequest(value, path, previous, keeping, time.monotonic())
            return None

    def check(self, value: str, current: str, keeping: str) -> Optional[str]:
        """The set-parameters check of a new graph_file `value` (`current`: the value it
        has, `keeping`: the file of the graph in use): None when it may be set (a switch
        is reserved, or it puts back a refused switch's value), else the reply's reason
        (logged)."""
        if self.putting_back(value):
            return None
        try:
            refusal = self.request(value, current, keeping)
        except Exception as err:  # noqa: B902 - a bug must not take the node down
            self._log(traceback.format_exc())
            return f'internal error: {err}'
        if refusal is None:
            return None
        reason = f'graph_file {value!r} refused, keeping {keeping}: {refusal}'
        self._log(reason)
        return reason

    def set_to(self, value: str, keeping: str, inform: Callable[[str], None]) -> None:
        """graph_file has taken `value` (after `check`): load the reserved switch (saying
        so through `inform`), or end a put-back."""
        request = self.loading
        if self.putting_back(value):
            self.finished()
        elif request is not None:
            inform(f'graph_file: loading {request.path} off the executor; the node stays '
                   f'on {keeping} until it is ready')
            self.start()

    def start(self) -> None:
        """Load the reserved switch on a thread of its own (a daemon: SIGTERM does not
        wait for a load to end)."""
        with self._lock:
            request = self._request
            if request is None or self._putting_back:
                return
        threading.Thread(target=self._load, args=(request,), daemon=True,
                         name='andor_planner graph switch').start()

    def _load(self, request: SwitchRequest) -> None:
        try:
            loaded = self._load_graph(request.value)
            planner = self._prepare(loaded.graph)
        except PlannerConfigError as err:
            self._end_refused(request, told(err.lines))
            return
        except Exception as err:  # noqa: B902 - a bug (or no memory): refused, node lives
            self._log(f'graph switch: internal error {type(err).__name__}: {err}\n'
                      + traceback.format_exc())
            self._end_refused(request, [f'internal error while loading: '
                                        f'{type(err).__name__}; see the node log'])
            return
        if self._stopping:
            return
        refusal = self._apply(request, loaded, planner)
        if refusal is None:
            self.finished()
        else:
            self._end_refused(request, *refusal)

    def _end_refused(self, request: SwitchRequest, problems: list[str],
                     code: RejectionCode = RejectionCode.GRAPH_ERROR) -> None:
        if self._stopping:
            return
        self.refused()
        # The problems quote at most a token of a graph file, nothing of any other file.
        reason = (f'graph_file {request.path} not loaded, keeping {request.keeping}:\n'
                  + '\n'.join(problems))
        self._log(reason)
        self._refuse(request, Outcome.rejected(GRAPH_REFUSED, request.path, None,
                                               Rejection(code, reason)))

    def refused(self) -> None:
        """The switch will not happen: from now on only putting the parameter back is let
        through, until `finished()`."""
        with self._lock:
            self._putting_back = True

    def putting_back(self, value: str) -> bool:
        """Whether a change of graph_file to `value` is the node putting back the value
        of a refused switch (it loads nothing)."""
        with self._lock:
            return self._putting_back and self._request is not None \
                and value == self._request.previous

    def finished(self) -> None:
        """The switch is over (applied, or refused and put back): another may come."""
        with self._lock:
            self._request = None
            self._putting_back = False

    def stop(self) -> None:
        """The node is stopping: a load that ends now changes nothing."""
        self._stopping = True


def switched_event(loaded: LoadedGraph) -> Outcome:
    """The event that says the node switched to `loaded`."""
    top = loaded.graph.top.scope
    return Outcome(True, GRAPH_SWITCHED, loaded.path, top,
                   f'switched to graph {top} from {loaded.path}; starting over on it')


def cannot_be_a_graph_file(path: str) -> Optional[str]:
    """Why `path` cannot be loaded as a graph file, judged on what ``stat`` says alone
    (nothing is opened: a named pipe would block the opener), or None."""
    try:
        status = os.stat(path)
    except OSError as err:
        return f'{path}: error: cannot read the file: {err.strerror}'
    if not stat.S_ISREG(status.st_mode):
        return (f'{path}: error: cannot read the file: '
                f'{not_regular(status.st_mode, MAX_FILE_BYTES)}')
    if status.st_size > MAX_FILE_BYTES:
        return (f'{path}: error: the file is {status.st_size} bytes, above the limit of '
                f'{MAX_FILE_BYTES} bytes for a graph file')
    return None


def told(problems: list[str]) -> list[str]:
    """The first PROBLEMS_TOLD problems, and how many more there are."""
    if len(problems) <= PROBLEMS_TOLD:
        return list(problems)
    return problems[:PROBLEMS_TOLD] + [f'... and {len(problems) - PROBLEMS_TOLD} more '
                                       'problem(s); `andor validate` lists them all']
