"""What the node publishes of the planner's state, and when.

The latched outputs (``~/feasible`` with its delta, ``~/assignments``, each agent's
``~/<agent>/next_action``) and the picture (``~/graph_state`` and ``~/graph_dot``), each
paced by a `Coalescer`; the task's structure (``~/graph``), once per loaded graph; the plan
summary ``~/feasible`` shows (exact after every change on a graph up to
PROGRESS_EXACT_ITEMS items, at most every progress_period seconds above); the picture built
only for a subscriber, and less often when it is expensive.

Everything here runs under the node's session lock (the report worker, the services, the
parameter callbacks), except `on_dot_matched`, an executor callback that only sets a flag
and wakes the worker. The node creates the publishers; this class decides what goes out.
"""
from __future__ import annotations

import time
from typing import Callable, Optional

from rclpy.publisher import Publisher
from std_msgs.msg import String

from ..core.documents import assignments_document, dumps, plan_summary, scoped_name
from ..core.dot import to_dot
from ..core.feasible_delta import FeasibleWriter
from ..core.graph_document import graph_document, graph_state_document
from ..core.planner import Planner
from .coalescer import Coalescer
from .interface import ASSIGNMENTS, FEASIBLE, FEASIBLE_DELTA, GRAPH, GRAPH_DOT, GRAPH_STATE

#: Graphs up to this many nodes and hyper-arcs get the plan behind ~/feasible's progress
#: after every change (it takes well under a millisecond there); bigger ones at most every
#: progress_period seconds.
PROGRESS_EXACT_ITEMS = 2000
#: Building the picture (DOT, graph state) may take at most this share of the node's time:
#: on a big graph (an 11 MB DOT at 10 000 legs) it goes out less often than dot_period.
DOT_TIME_SHARE = 0.1
#: Seconds between two looks for a picture subscriber while a picture is owed (the
#: publishers' matched events say so at once; this is in case they never come).
DOT_RECHECK_PERIOD = 1.0


class StateOutput:
    """The node's state publications: what is due, what changed, what nobody reads.

    `publishers` maps the topic names FEASIBLE, FEASIBLE_DELTA, ASSIGNMENTS, GRAPH,
    GRAPH_STATE and GRAPH_DOT to the node's publishers, `next_action` each agent to its own.
    `planner()` gives the session's current planner (a graph switch replaces it);
    `dot_enabled()` the publish_dot parameter; `wake()` wakes the report worker, which
    sleeps until `due_in()` and then calls `publish_due()`.
    """

    def __init__(self, planner: Callable[[], Planner], publishers: dict[str, Publisher],
                 next_action: dict[str, Publisher], *, publish_period: float,
                 dot_period: float, progress_period: float,
                 dot_enabled: Callable[[], bool], wake: Callable[[], None]):
        self._planner = planner
        self._feasible_pub = publishers[FEASIBLE]
        self._delta_pub = publishers[FEASIBLE_DELTA]
        self._assignments_pub = publishers[ASSIGNMENTS]
        self._graph_pub = publishers[GRAPH]
        # The picture's topics, each with its builder and whether it is on: the state for
        # the structure in ~/graph always, the DOT while publish_dot is.
        self._pictures = ((GRAPH_STATE, publishers[GRAPH_STATE],
                           lambda planner: dumps(graph_state_document(planner)),
                           lambda: True),
                          (GRAPH_DOT, publishers[GRAPH_DOT], to_dot, dot_enabled))
        self._next_action_pubs = next_action
        self._dot_enabled = dot_enabled
        self._wake = wake
        self._next_action: dict[str, Optional[str]] = dict.fromkeys(next_action)
        self._published_revision: Optional[int] = None
        # The revision each picture topic last had, and what ~/graph was last built from.
        self._picture_revision: dict[str, Optional[int]] = dict.fromkeys(
            topic for topic, *_ in self._pictures)
        self._graph_of: Optional[tuple] = None
        # The feasible documents of the current run, item by item, and their deltas.
        self._writer: Optional[FeasibleWriter] = None
        self._delta_follows = False         # the last document's delta was published
        # The plan summary ~/feasible shows: (planner, revision, summary, when computed).
        self._summary: Optional[tuple[Planner, int, dict, float]] = None
        self._published_summary: Optional[dict] = None
        self._dot_owed = False              # a state change whose DOT nobody took yet
        self.dot_wanted = False             # a picture subscriber appeared
        self._dot_recheck_at = 0.0
        self._dot_period = dot_period
        self.progress_period = progress_period
        self._state_out = Coalescer(publish_period, self._publish_latched)
        self._dot_out = Coalescer(dot_period, self.publish_dot)

    # -- the periods (parameters settable at run time) --------------------------------------
    @property
    def publish_period(self) -> float:
        return self._state_out.period

    @publish_period.setter
    def publish_period(self, value: float) -> None:
        self._state_out.period = value

    @property
    def dot_period(self) -> float:
        return self._dot_period

    @dot_period.setter
    def dot_period(self, value: float) -> None:
        self._dot_out.period = self._dot_period = value

    # -- a state change ---------------------------------------------------------------------
    def changed(self, force: bool = False, now: bool = False) -> None:
        """Republish if the planner changed since it was last published: at once with
        `force` (everything, even what seems unchanged) or `now`, else through the
        coalescers (the worker is woken for what they hold back)."""
        if force:
            self._published_revision = None
            self._picture_revision = dict.fromkeys(self._picture_revision)
            self._next_action = dict.fromkeys(self._next_action)
        if self._planner().revision == self._published_revision:
            return
        if force or now:
            self._state_out.flush()
            self._dot_out.flush()
        else:
            self._state_out.changed()
            self._dot_out.changed()
            if self._state_out.pending or self._dot_out.pending:
                self._wake()

    def due_in(self) -> list[float]:
        """Seconds until each held-back publication is due (<= 0: now)."""
        due = [d for d in (self._state_out.due_in(), self._dot_out.due_in(),
                           self._progress_due_in()) if d is not None]
        if self._dot_owed:
            due.append(self._dot_recheck_at - time.monotonic())
        return due

    def publish_due(self) -> None:
        """The worker: publish what has come due."""
        self._state_out.publish_if_due()
        self._offer_dot()
        self._dot_out.publish_if_due()
        self._refresh_progress_if_due()

    # -- the latched state ------------------------------------------------------------------
    def _publish_latched(self) -> None:
        """~/feasible (and its delta), ~/assignments and the next actions, when the state
        or the plan summary changed since they were last published."""
        planner = self._planner()
        summary = self._plan_summary(planner)
        new_state = planner.revision != self._published_revision
        if not new_state and summary == self._published_summary:
            return
        self._published_revision, self._published_summary = planner.revision, summary
        if self._writer is None or self._writer.planner is not planner:
            self._writer = FeasibleWriter(planner)
            self._delta_follows = False
        self._feasible_pub.publish(String(data=self._writer.text(summary)))
        if new_state:
            self._publish_assignments(planner)
            # After the state: on a big graph the structure takes a while to build.
            self._publish_graph(planner)
        # A delta only for a subscriber; one who comes after a gap gets every item.
        if self._delta_pub.get_subscription_count() > 0:
            self._delta_pub.publish(String(data=self._writer.delta(
                full=not self._delta_follows)))
            self._delta_follows = True
        else:
            self._delta_follows = False

    def _publish_graph(self, planner: Planner) -> None:
        """~/graph, when the planner is on another graph (or other agents) than the one
        last published: at start-up, after a graph switch; a reset keeps the structure."""
        held = self._graph_of
        if held is not None and held[0] is planner.graph and (
                held[1] is planner.arc_agent or held[1] == planner.arc_agent):
            return
        self._graph_of = (planner.graph, planner.arc_agent)
        self._graph_pub.publish(String(data=dumps(graph_document(planner))))

    def _publish_assignments(self, planner: Planner) -> None:
        assignments = planner.assignments()
        self._assignments_pub.publish(
            String(data=dumps(assignments_document(planner, assignments))))
        for agent, publisher in self._next_action_pubs.items():
            arc = assignments.get(agent)
            action = '' if arc is None else scoped_name(planner.arc_item(arc))
            if action != self._next_action[agent]:
                self._next_action[agent] = action
                publisher.publish(String(data=action))

    # -- the plan summary (progress, human_needed) ------------------------------------------
    def _progress_lags(self, planner: Planner) -> bool:
        """Whether ~/feasible may show the summary of an earlier plan (a big graph)."""
        graph = planner.graph
        return self.progress_period > 0 and \
            len(graph.nodes) + len(graph.arcs) > PROGRESS_EXACT_ITEMS

    def _plan_summary(self, planner: Planner) -> dict:
        """The summary ~/feasible shows now: this state's, or on a big graph the last one
        computed (the worker brings it up to date when `_progress_due_in` says so)."""
        held = self._summary
        if held is not None and held[0] is planner and (
                held[1] == planner.revision or self._progress_lags(planner)):
            return held[2]
        return self._compute_summary(planner)

    def _compute_summary(self, planner: Planner) -> dict:
        summary = plan_summary(planner)
        self._summary = (planner, planner.revision, summary, time.monotonic())
        return summary

    def _progress_due_in(self) -> Optional[float]:
        """Seconds until the shown plan summary is to be brought up to date (<= 0: now),
        None when it is up to date."""
        held, planner = self._summary, self._planner()
        if held is None or held[0] is not planner or held[1] == planner.revision:
            return None
        return held[3] + self.progress_period - time.monotonic()

    def _refresh_progress_if_due(self) -> None:
        due = self._progress_due_in()
        if due is not None and due <= 0:
            self._compute_summary(self._planner())
            self._state_out.changed()

    # -- the picture ------------------------------------------------------------------------
    def publish_dot(self) -> None:
        """The picture now (~/graph_state, and ~/graph_dot if publish_dot is on), where the
        state changed and someone subscribes; else owed until someone does."""
        planner = self._planner()
        owed, started, built = False, time.monotonic(), False
        for topic, publisher, build, enabled in self._pictures:
            if not enabled() or planner.revision == self._picture_revision[topic]:
                continue
            if publisher.get_subscription_count() == 0:
                owed = True             # built when someone subscribes (see _offer_dot)
                continue
            self._picture_revision[topic] = planner.revision
            publisher.publish(String(data=build(planner)))
            built = True
        self._dot_owed = owed
        if built:
            # The next one waits at least DOT_TIME_SHARE's inverse times as long as this took.
            self._dot_out.period = max(self._dot_period,
                                       (time.monotonic() - started) / DOT_TIME_SHARE)

    def on_dot_matched(self, info) -> None:
        """Executor callback: a picture subscriber (~/graph_state, ~/graph_dot) appeared (or
        left)."""
        if info.current_count_change > 0:
            self.dot_wanted = True
            self._wake()

    def _offer_dot(self) -> None:
        """A picture owed and now wanted goes out (at once, or when dot_period since the
        last one ends)."""
        wanted, self.dot_wanted = self.dot_wanted, False
        if self._dot_owed and (wanted or time.monotonic() >= self._dot_recheck_at):
            self._dot_recheck_at = time.monotonic() + DOT_RECHECK_PERIOD
            if any(publisher.get_subscription_count() > 0
                   for _topic, publisher, _build, _enabled in self._pictures):
                self._dot_out.changed()
