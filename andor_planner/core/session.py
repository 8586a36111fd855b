"""A planning session: the single entry point for reports, whichever face they come from.

The ROS node, the command line and the tests all go through `Session.submit` (reports),
`Session.undo` and `Session.reset` (and `Session.switch_graph` for a run-time graph switch).
With a journal, every accepted change is on disk before the call returns, and a new session
on the same journal resumes where the last one was, on the graph it was on. The journal is
held for the session's life: a second session on it is refused (JournalLocked).
"""
from __future__ import annotations

from typing import Callable, Optional, Sequence, Union

from .agents import AgentConfig
from .graph import load_graph, TaskGraph
from .journal import (agents_difference, AvailabilityEntry, Entry, FailureEntry, GraphEntry,
                      GraphRef, JournalContents, JournalDamaged, JournalFile, JournalHeader,
                      JournalLocked, PlannerOptions, replay, ReportEntry, ResetEntry,
                      UndoEntry)
from .outcomes import excerpt, Outcome, Rejection, RejectionCode as Code
from .planner import AVAILABILITY, FAILED, Planner
from .problems import AndOrError, JournalError, ReportFormatError
from .reports import parse_availability, parse_report, ReportRequest

#: `replay` lives in journal_replay.py; it is named here too for the callers that import it here.
__all__ = ['replay', 'Session']


class Session:
    """One loaded graph, its planner state, and (optionally) its journal.

    `graph_loader` loads a graph file the journal names (a restart after a run-time switch
    resumes on the graph switched to); it defaults to `load_graph`.
    """

    def __init__(self, graph: TaskGraph, agents: Optional[AgentConfig] = None, *,
                 auto_solve_parents: bool = False, lower_leaves: str = 'auto',
                 failures_to_block: int = 1, journal_file: Optional[str] = None,
                 log: Optional[Callable[[str], None]] = None,
                 graph_loader: Optional[Callable[[str], TaskGraph]] = None,
                 first_revision: int = 1):
        self.planner = Planner(graph, agents, auto_solve_parents=auto_solve_parents,
                               lower_leaves=lower_leaves, failures_to_block=failures_to_block,
                               first_revision=first_revision)
        self.graph = graph
        self.journal_file = journal_file or None
        self.journal_error: Optional[str] = None
        self.replayed = 0
        self._log = log or (lambda message: None)
        self._load_graph = graph_loader or load_graph
        self._journal: Optional[JournalFile] = None
        self._started_with = GraphRef.of(graph)
        self._segment = 1
        self._closed = False
        self._sync_each = True          # false inside submit_all: one fsync for the batch
        if self.journal_file:
            self._open_journal()

    @property
    def options(self) -> PlannerOptions:
        return PlannerOptions(self.planner.auto_solve_parents, self.planner.lower_leaves,
                              self.planner.failures_to_block)

    @property
    def header(self) -> JournalHeader:
        """The header of this session's journal segment."""
        return self._segment_header(self._segment)

    def _segment_header(self, segment: int) -> JournalHeader:
        """The header of a segment that starts from the planner's present state."""
        return JournalHeader(GraphRef.of(self.graph), self.options, self.planner.agents,
                             self._started_with, segment,
                             first_revision=self.planner.revision,
                             unavailable=tuple(self.planner.unavailable_agents.items()))

    # ------------------------------------------------------------------------------------
    def submit(self, kind: str, payload: Union[str, bytes]) -> list[Outcome]:
        """Parse a payload (bare name, JSON object or list) and apply its items in order.
        A payload that cannot be read is one rejected outcome; nothing is applied. `kind`
        is node, hyperarc, failed (items may carry a reason) or availability."""
        if kind == AVAILABILITY:
            return [self.submit_availability(payload)]
        try:
            items = parse_report(payload, failure=kind == FAILED)
        except ReportFormatError as err:
            return [_malformed(kind, payload, err)]
        return self.submit_items(kind, items)

    def submit_availability(self, payload: Union[str, bytes]) -> Outcome:
        """Parse ``{"agent", "available", "reason"}`` and apply it."""
        try:
            request = parse_availability(payload)
        except ReportFormatError as err:
            return _malformed(AVAILABILITY, payload, err)
        return self.set_availability(request.agent, request.available, request.reason)

    def submit_all(self, reports: Sequence[tuple[str, Union[str, bytes]]]
                   ) -> list[list[Outcome]]:
        """`submit` for several (kind, payload) reports in order, with one fsync for all of
        them: every change accepted is on disk when this returns. If the journal fails,
        none of the batch's changes is kept: its accepted reports are taken back, from the
        state and the journal, and answered as refused. (Availability changes are not
        reports that undo can take back: a batch holding one is applied one at a time.)"""
        if self._journal is None or self.journal_error or self.closed or any(
                kind == AVAILABILITY for kind, _ in reports):
            return [self.submit(kind, payload) for kind, payload in reports]
        start = self._journal.end
        self._sync_each = False
        try:
            results = [self.submit(kind, payload) for kind, payload in reports]
        finally:
            self._sync_each = True
        accepted = sum(outcome.accepted for outcomes in results for outcome in outcomes)
        if accepted and not self.journal_error:
            try:
                self._journal.sync()
            except JournalError as err:
                self._journal_failed(err)
        if not self.journal_error:
            return results
        self._journal.cut_back(start)
        for _ in range(accepted):
            self.planner.undo(withdraw=True)
        return [[_refused(outcome, self.journal_error) if outcome.accepted else outcome
                 for outcome in outcomes] for outcomes in results]

    def submit_items(self, kind: str, items: list[ReportRequest]) -> list[Outcome]:
        if kind == FAILED:
            return [self.report_failure(item.name, item.graph, item.agent, item.reason)
                    for item in items]
        return [self.report(kind, item.name, item.graph, item.agent) for item in items]

    def report(self, kind: str, name: str, scope: Optional[str] = None,
               agent: Optional[str] = None) -> Outcome:
        refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected(kind, name, scope, refusal, agent)
        outcome = self.planner.report(kind, name, scope, agent)
        if outcome.accepted and not self._record(ReportEntry(kind, name, outcome.scope,
                                                             agent)):
            self.planner.undo(withdraw=True)
            return _refused(outcome, self.journal_error)
        return outcome

    def report_failure(self, name: str, scope: Optional[str] = None,
                       agent: Optional[str] = None, reason: str = '') -> Outcome:
        """A hyper-arc an agent tried and could not do (see `Planner.report_failure`)."""
        refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected(FAILED, name, scope, refusal, agent)
        outcome = self.planner.report_failure(name, scope, agent, reason)
        if outcome.accepted and not self._record(FailureEntry(name, outcome.scope,
                                                              outcome.agent, reason)):
            self.planner.undo(withdraw=True)
            return _refused(outcome, self.journal_error)
        return outcome

    def set_availability(self, agent: str, available: bool, reason: str = '') -> Outcome:
        """Mark an agent available or not (see `Planner.set_availability`); journaled
        before it is applied."""
        refusal = self._refusal()
        if refusal is None and agent in self.planner.agents.agents and not self._record(
                AvailabilityEntry(agent, available, reason)):
            refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected(AVAILABILITY, agent, None, refusal, agent)
        return self.planner.set_availability(agent, available, reason)

    def undo(self) -> Outcome:
        refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected('undo', '', None, refusal)
        if not self.planner.history:
            return self.planner.undo()
        last = self.planner.history[-1]
        if not self._record(UndoEntry()):
            return Outcome.rejected('undo', last.name, last.scope, self._refusal())
        return self.planner.undo()

    def reset(self) -> Outcome:
        refusal = self._refusal()
        if refusal is None and not self._record(ResetEntry()):
            refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected('reset', '', None, refusal)
        self.planner.reset()
        self._new_segment()
        return Outcome(True, 'reset', '', None, 'back to the initial state')

    def _refusal(self) -> Optional[Rejection]:
        """Why no change can be accepted now (closed, or the journal is broken), or None."""
        if self.closed:
            return Rejection(Code.SESSION_CLOSED, 'refused: the session is closed')
        if self.journal_error:
            return Rejection(Code.JOURNAL_ERROR, 'refused: the journal cannot be written '
                             f'({self.journal_error}); progress would be lost')
        return None

    def planner_for(self, graph: TaskGraph, first_revision: Optional[int] = None,
                    unavailable: Optional[dict[str, str]] = None) -> Planner:
        """A fresh planner for `graph` with this session's agents, options and agents'
        availability, for `switch_graph`. It only reads the session, so a caller can build
        it on a thread of its own (a large graph takes seconds) while the session goes on
        answering. Its revisions go on above this session's (by default)."""
        planner = self.planner
        return Planner(graph, planner.agents,
                       auto_solve_parents=planner.auto_solve_parents,
                       lower_leaves=planner.lower_leaves,
                       failures_to_block=planner.failures_to_block,
                       first_revision=(planner.revision + 1 if first_revision is None
                                       else first_revision),
                       unavailable=(planner.unavailable_agents if unavailable is None
                                    else unavailable))

    def switch_graph(self, graph: TaskGraph, planner: Optional[Planner] = None) -> Outcome:
        """Start over on another graph (a run-time switch), with the same agents and
        options; `planner` is `planner_for(graph)` built beforehand, or None to build it
        here. With a journal, the switch is an entry, on disk before this returns, and
        the journal goes on in a new segment headed by the new graph: a restart resumes on
        it, also with the old graph on its command line. Refused (nothing changes) when
        the session is closed or its journal cannot be written."""
        if planner is not None and (planner.graph is not graph or PlannerOptions(
                planner.auto_solve_parents, planner.lower_leaves,
                planner.failures_to_block) != self.options):
            raise ValueError('switch_graph needs planner_for(graph) of this session')
        action, name = 'graph', graph.path
        refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected(action, name, None, refusal)
        planner = planner or self.planner_for(graph)
        self._bring_up_to_date(planner)
        if not self._record(GraphEntry(GraphRef.of(graph))):
            return Outcome.rejected(action, name, None, self._refusal())
        self.graph, self.planner, self.replayed = graph, planner, 0
        self._new_segment()
        return Outcome(True, action, name, graph.top.scope,
                       f'switched to graph {graph.top.scope} ({graph.path}), from its start')

    def _bring_up_to_date(self, planner: Planner) -> None:
        """A planner built beforehand, while this session went on answering: the agents
        away now are away on it too, and its revisions go on from this session's."""
        now, then = self.planner.unavailable_agents, planner.unavailable_agents
        for agent in sorted(set(now) ^ set(then)):
            planner.set_availability(agent, agent not in now, now.get(agent, ''))
        planner.start_at_revision(self.planner.revision + 1)

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Let go of the journal; every later report, undo or reset is refused."""
        self._closed = True
        if self._journal is not None:
            self._journal.close()
            self._journal = None

    # ------------------------------------------------------------------------------------
    def _record(self, entry: Entry) -> bool:
        if self._journal is None:
            return True
        try:
            self._journal.append(entry, sync=self._sync_each)
            return True
        except JournalError as err:
            self._journal_failed(err)
            return False

    def _journal_failed(self, err: JournalError) -> None:
        self.journal_error = str(err)
        self._log(f'journal: {err}')

    def _new_segment(self) -> None:
        """After a reset or a switch (their entry on disk): the journal goes on in a new
        segment, so a restart replays only what follows. Best effort: if the new file
        cannot be made, the journal goes on in the old one, which replays the same."""
        if self._journal is None:
            return
        try:
            written, _ = self._journal.start_segment(self._segment_header(self._segment + 1))
            self._segment = written.segment
        except JournalError as err:
            self._log(f'journal: {err}; the journal goes on in one file (a restart '
                      'replays it from its start)')

    def _open_journal(self) -> None:
        """Resume from the journal; when it cannot be written, every change is refused.
        Raises JournalLocked when another planner holds it."""
        try:
            self._journal = JournalFile(self.journal_file)
            for staged in self._journal.removed_staged:
                self._log(f'journal: removed {staged}, left by a planner killed while it '
                          'started a new segment (the journal itself holds the whole run)')
            self._resume(self._journal)
        except JournalLocked:
            self.close()
            raise
        except JournalError as err:
            self.journal_error = str(err)
            self._log(f'journal: {err}')

    def _resume(self, journal: JournalFile) -> None:
        """Replay the journal (one that must not be replayed is moved aside first) and
        position it after its last whole entry."""
        try:
            contents = journal.read()
        except JournalDamaged as err:
            self._start_fresh(journal, err.aside_as, str(err))
            return
        for warning in contents.warnings:
            self._log(f'journal: {warning}')
        if contents.header is None:          # no file yet, or an empty one
            journal.start(self.header)
            return
        graph = self._graph_to_resume_on(contents)
        reason = contents.mismatch(GraphRef.of(graph), self.options)
        if reason is not None:
            self._start_fresh(journal, 'foreign', f'{journal.path} {reason}')
            return
        if graph is not self.graph:
            self._log(f'journal: resuming on graph {graph.top.scope} ({graph.path}), which '
                      'the run had switched to, not on the graph it was started with '
                      f'({self.graph.path})')
            self.graph = graph
        header = contents.header
        # The run goes on counting where it was, with the agents away that were away.
        self.planner = self.planner_for(self.graph, contents.run_first_revision,
                                        contents.run_unavailable)
        self._started_with, self._segment = header.started_with, header.segment
        changed = header.agents and agents_difference(header.agents, self.planner.agents)
        if changed:
            self._log(f'journal: the agents have changed since the journal was written '
                      f'({changed}); its reports are replayed as they were')
        self.replayed = replay(self.planner, contents.run_entries, self._log)
        journal.resume_after(contents)

    def _graph_to_resume_on(self, contents: JournalContents) -> TaskGraph:
        """This session's graph, or the one the run had switched to at run time when the
        journal says it was started with this session's graph (and that file is still the
        graph it was)."""
        current = contents.graph
        if current.hash == self.graph.content_hash:
            return self.graph
        if contents.header.started_with.hash != self.graph.content_hash or not current.file:
            return self.graph                # another run's journal: mismatch says so
        try:
            graph = self._load_graph(current.file)
        except AndOrError as err:
            self._log(f'journal: the run had switched to graph {current.file}, which does '
                      f'not load now ({str(err).splitlines()[0]})')
            return self.graph
        if graph.content_hash != current.hash:
            self._log(f'journal: the run had switched to graph {current.file}, which has '
                      'changed since')
            return self.graph
        return graph

    def _start_fresh(self, journal: JournalFile, why: str, message: str) -> None:
        aside = journal.move_aside(why)
        self._log(f'journal: {message}; moved it to {aside} and started fresh')
        journal.start(self.header)


def _malformed(kind: str, payload: Union[str, bytes], err: Exception) -> Outcome:
    text = payload[:200] if isinstance(payload, str) else payload[:200].decode(
        'utf-8', 'replace')
    return Outcome.rejected(kind, excerpt(text), None, Rejection(
        Code.MALFORMED, f'malformed report: {err}'))


def _refused(outcome: Outcome, journal_error: Optional[str]) -> Outcome:
    """An accepted report the journal could not keep: refused, as if never applied."""
    return outcome.refused(Rejection(Code.JOURNAL_ERROR, 'refused: the journal cannot be '
                                     f'written ({journal_error}); progress would be lost'))
