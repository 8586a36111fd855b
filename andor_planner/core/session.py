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
from .journal import (agents_difference, Entry, GraphEntry, GraphRef, JournalContents,
                      JournalDamaged, JournalFile, JournalHeader, JournalLocked,
                      PlannerOptions, replay, ReportEntry, ResetEntry, UndoEntry)
from .outcomes import Outcome, Rejection, RejectionCode
from .planner import Planner
from .problems import AndOrError, JournalError, ReportFormatError
from .reports import parse_report, ReportRequest

#: `replay` lives in journal.py; it is named here too for the callers that import it here.
__all__ = ['replay', 'Session']


class Session:
    """One loaded graph, its planner state, and (optionally) its journal.

    `graph_loader` loads a graph file the journal names (a restart after a run-time switch
    resumes on the graph switched to); it defaults to `load_graph`.
    """

    def __init__(self, graph: TaskGraph, agents: Optional[AgentConfig] = None, *,
                 auto_solve_parents: bool = False, lower_leaves: str = 'auto',
                 journal_file: Optional[str] = None,
                 log: Optional[Callable[[str], None]] = None,
                 graph_loader: Optional[Callable[[str], TaskGraph]] = None):
        self.planner = Planner(graph, agents, auto_solve_parents=auto_solve_parents,
                               lower_leaves=lower_leaves)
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
        return PlannerOptions(self.planner.auto_solve_parents, self.planner.lower_leaves)

    @property
    def header(self) -> JournalHeader:
        """The header of this session's journal segment."""
        return JournalHeader(GraphRef.of(self.graph), self.options, self.planner.agents,
                             self._started_with, self._segment)

    # ------------------------------------------------------------------------------------
    def submit(self, kind: str, payload: Union[str, bytes]) -> list[Outcome]:
        """Parse a payload (bare name, JSON object or list) and apply its items in order.
        A payload that cannot be read is one rejected outcome; nothing is applied."""
        try:
            items = parse_report(payload)
        except ReportFormatError as err:
            text = payload if isinstance(payload, str) else payload[:200].decode(
                'utf-8', 'replace')
            return [Outcome(False, kind, _excerpt(text), None, f'malformed report: {err}')]
        return self.submit_items(kind, items)

    def submit_all(self, reports: Sequence[tuple[str, Union[str, bytes]]]
                   ) -> list[list[Outcome]]:
        """`submit` for several (kind, payload) reports in order, with one fsync for all of
        them: every change accepted is on disk when this returns. If the journal fails,
        none of the batch's changes is kept: its accepted reports are taken back, from the
        state and the journal, and answered as refused."""
        if self._journal is None or self.journal_error or self.closed:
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
        return [self.report(kind, item.name, item.graph, item.agent) for item in items]

    def report(self, kind: str, name: str, scope: Optional[str] = None,
               agent: Optional[str] = None) -> Outcome:
        if self.closed:
            return Outcome(False, kind, name, scope, 'refused: the session is closed', agent)
        if self.journal_error:
            return Outcome(False, kind, name, scope, 'refused: the journal cannot be '
                           f'written ({self.journal_error}); progress would be lost', agent)
        outcome = self.planner.report(kind, name, scope, agent)
        if outcome.accepted and not self._record(ReportEntry(kind, name, outcome.scope,
                                                             agent)):
            self.planner.undo(withdraw=True)
            return _refused(outcome, self.journal_error)
        return outcome

    def undo(self) -> Outcome:
        if self.closed:
            return Outcome(False, 'undo', '', None, 'refused: the session is closed')
        if self.journal_error:
            return Outcome(False, 'undo', '', None, 'refused: the journal cannot be written '
                           f'({self.journal_error})')
        if not self.planner.history:
            return self.planner.undo()
        last = self.planner.history[-1]
        if not self._record(UndoEntry()):
            return Outcome(False, 'undo', last.name, last.scope, 'refused: the journal '
                           f'cannot be written ({self.journal_error})')
        return self.planner.undo()

    def reset(self) -> Outcome:
        if self.closed:
            return Outcome(False, 'reset', '', None, 'refused: the session is closed')
        if self.journal_error:
            return Outcome(False, 'reset', '', None, 'refused: the journal cannot be written '
                           f'({self.journal_error})')
        if not self._record(ResetEntry()):
            return Outcome(False, 'reset', '', None, 'refused: the journal cannot be written '
                           f'({self.journal_error})')
        self.planner.reset()
        self._new_segment()
        return Outcome(True, 'reset', '', None, 'back to the initial state')

    def planner_for(self, graph: TaskGraph) -> Planner:
        """A fresh planner for `graph` with this session's agents and options, for
        `switch_graph`. It only reads the session, so a caller can build it on a thread of
        its own (a large graph takes seconds) while the session goes on answering."""
        return Planner(graph, self.planner.agents,
                       auto_solve_parents=self.planner.auto_solve_parents,
                       lower_leaves=self.planner.lower_leaves)

    def switch_graph(self, graph: TaskGraph, planner: Optional[Planner] = None) -> Outcome:
        """Start over on another graph (a run-time switch), with the same agents and
        options; `planner` is `planner_for(graph)` built beforehand, or None to build it
        here. With a journal, the switch is an entry, on disk before this returns, and
        the journal goes on in a new segment headed by the new graph: a restart resumes on
        it, also with the old graph on its command line. Refused (nothing changes) when
        the session is closed or its journal cannot be written."""
        if planner is not None and (planner.graph is not graph or PlannerOptions(
                planner.auto_solve_parents, planner.lower_leaves) != self.options):
            raise ValueError('switch_graph needs planner_for(graph) of this session')
        action, name = 'graph', graph.path
        if self.closed:
            return Outcome.rejected(action, name, None, Rejection(
                RejectionCode.SESSION_CLOSED, 'refused: the session is closed'))
        if self.journal_error:
            return Outcome.rejected(action, name, None, Rejection(
                RejectionCode.JOURNAL_ERROR, 'refused: the journal cannot be written '
                f'({self.journal_error})'))
        planner = planner or self.planner_for(graph)
        if not self._record(GraphEntry(GraphRef.of(graph))):
            return Outcome.rejected(action, name, None, Rejection(
                RejectionCode.JOURNAL_ERROR, 'refused: the journal cannot be written '
                f'({self.journal_error})'))
        self.graph, self.planner, self.replayed = graph, planner, 0
        self._new_segment()
        return Outcome(True, action, name, graph.top.scope,
                       f'switched to graph {graph.top.scope} ({graph.path}), from its start')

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
            written, _ = self._journal.start_segment(
                JournalHeader(GraphRef.of(self.graph), self.options, self.planner.agents,
                              self._started_with, self._segment + 1))
            self._segment = written.segment
        except JournalError as err:
            self._log(f'journal: {err}; the journal goes on in one file (a restart '
                      'replays it from its start)')

    def _open_journal(self) -> None:
        """Resume from the journal; when it cannot be written, every change is refused.
        Raises JournalLocked when another planner holds it."""
        try:
            self._journal = JournalFile(self.journal_file)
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
            self.graph, self.planner = graph, self.planner_for(graph)
        header = contents.header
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


def _refused(outcome: Outcome, journal_error: Optional[str]) -> Outcome:
    """An accepted report the journal could not keep: refused, as if never applied."""
    return Outcome(False, outcome.action, outcome.name, outcome.scope, 'refused: the journal '
                   f'cannot be written ({journal_error}); progress would be lost',
                   outcome.agent)


def _excerpt(text: str) -> str:
    text = text.strip()
    return text if len(text) <= 60 else text[:57] + '...'
