"""A planning session: the single entry point for reports, whichever face they come from.

The ROS node, the command line and the tests all go through `Session.submit` (reports),
`Session.undo` and `Session.reset`. With a journal, every accepted change is on disk before
the call returns, and a new session on the same journal resumes where the last one was.
"""
from __future__ import annotations

import json
import os
from typing import Callable, Optional, Sequence, Union

from .agents import AgentConfig
from .graph import TaskGraph
from .journal import (JournalDamaged, JournalHeader, JournalWriter, move_aside,
                      read_journal)
from .items import HYPERARC, NODE
from .outcomes import excerpt, Outcome, Rejection, RejectionCode as Code
from .planner import AVAILABILITY, FAILED, Planner
from .problems import JournalError, ReportFormatError
from .reports import parse_availability, parse_report, ReportRequest


class Session:
    """One loaded graph, its planner state, and (optionally) its journal."""

    def __init__(self, graph: TaskGraph, agents: Optional[AgentConfig] = None, *,
                 auto_solve_parents: bool = False, lower_leaves: str = 'auto',
                 failures_to_block: int = 1, journal_file: Optional[str] = None,
                 log: Optional[Callable[[str], None]] = None, first_revision: int = 1):
        self.planner = Planner(graph, agents, auto_solve_parents=auto_solve_parents,
                               lower_leaves=lower_leaves, failures_to_block=failures_to_block,
                               first_revision=first_revision)
        self.graph = graph
        self.journal_file = journal_file or None
        self.journal_error: Optional[str] = None
        self.replayed = 0
        self._log = log or (lambda message: None)
        self._journal: Optional[JournalWriter] = None
        self._closed = False
        self._sync_each = True          # false inside submit_all: one fsync for the batch
        if self.journal_file:
            self._open_journal()

    @property
    def header(self) -> JournalHeader:
        return JournalHeader(self.graph.content_hash, self.graph.top.scope,
                             self.planner.auto_solve_parents, self.planner.lower_leaves,
                             os.path.abspath(self.graph.path),
                             self.planner.failures_to_block)

    # ------------------------------------------------------------------------------------
    def submit(self, kind: str, payload: Union[str, bytes]) -> list[Outcome]:
        """Parse a payload (bare name, JSON object or list) and apply its items in order.
        A payload that cannot be read is one rejected outcome; nothing is applied."""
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

    def report_failure(self, name: str, scope: Optional[str] = None,
                       agent: Optional[str] = None, reason: str = '') -> Outcome:
        """A hyper-arc an agent tried and could not do (see `Planner.report_failure`)."""
        refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected(FAILED, name, scope, refusal, agent)
        outcome = self.planner.report_failure(name, scope, agent, reason)
        if outcome.accepted and not self._record({
                'op': FAILED, 'graph': outcome.scope, 'name': name, 'agent': outcome.agent,
                'reason': reason}):
            self.planner.undo(withdraw=True)
            return _refused(outcome, self.journal_error)
        return outcome

    def set_availability(self, agent: str, available: bool, reason: str = '') -> Outcome:
        """Mark an agent available or not (see `Planner.set_availability`); journaled
        before it is applied."""
        refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected(AVAILABILITY, agent, None, refusal, agent)
        planner = self.planner
        if agent in planner.agents.agents and not self._record({
                'op': AVAILABILITY, 'agent': agent, 'available': available,
                'reason': reason}):
            return Outcome.rejected(AVAILABILITY, agent, None, self._refusal(), agent)
        return planner.set_availability(agent, available, reason)

    def report(self, kind: str, name: str, scope: Optional[str] = None,
               agent: Optional[str] = None) -> Outcome:
        refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected(kind, name, scope, refusal, agent)
        outcome = self.planner.report(kind, name, scope, agent)
        if outcome.accepted and not self._record({
                'op': 'report', 'kind': kind, 'graph': outcome.scope, 'name': name,
                'agent': agent}):
            self.planner.undo(withdraw=True)
            return _refused(outcome, self.journal_error)
        return outcome

    def undo(self) -> Outcome:
        refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected('undo', '', None, refusal)
        if not self.planner.history:
            return self.planner.undo()
        last = self.planner.history[-1]
        if not self._record({'op': 'undo'}):
            return Outcome.rejected('undo', last.name, last.scope, self._refusal())
        return self.planner.undo()

    def reset(self) -> Outcome:
        refusal = self._refusal()
        if refusal is None and not self._record({'op': 'reset'}):
            refusal = self._refusal()
        if refusal is not None:
            return Outcome.rejected('reset', '', None, refusal)
        self.planner.reset()
        return Outcome(True, 'reset', '', None, 'back to the initial state')

    def _refusal(self) -> Optional[Rejection]:
        """Why no change can be accepted now (closed, or the journal is broken), or None."""
        if self.closed:
            return Rejection(Code.SESSION_CLOSED, 'refused: the session is closed')
        if self.journal_error:
            return Rejection(Code.JOURNAL_ERROR, 'refused: the journal cannot be written '
                             f'({self.journal_error}); progress would be lost')
        return None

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
    def _record(self, entry: dict) -> bool:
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

    def _open_journal(self) -> None:
        """Resume from the journal; when it cannot be written, every change is refused."""
        try:
            self._journal = self._resume(self.journal_file)
        except JournalError as err:
            self.journal_error = str(err)
            self._log(f'journal: {err}')

    def _resume(self, path: str) -> JournalWriter:
        """Replay the journal at `path` (one that must not be replayed is moved aside
        first) and return its writer, positioned after the last whole entry."""
        try:
            contents = read_journal(path)
        except JournalDamaged as err:
            aside = move_aside(path, 'damaged')
            self._log(f'journal: {err}; moved it to {aside} and started fresh')
            return JournalWriter(path, self.header, fresh=True)
        for warning in contents.warnings:
            self._log(f'journal: {warning}')
        if contents.header is None:          # no file yet, or nothing whole in it
            return JournalWriter(path, self.header, fresh=True)
        if contents.header != self.header:
            aside = move_aside(path, 'foreign')
            self._log(f'journal: {path} was written for another graph or other options '
                      f'(graph {contents.header.graph}, hash '
                      f'{contents.header.graph_hash[:12]}); moved it to {aside} and '
                      'started fresh')
            return JournalWriter(path, self.header, fresh=True)
        self.replayed = replay(self.planner, contents.entries, self._log)
        return JournalWriter(path, self.header, truncate_at=contents.torn_at)


def replay(planner: Planner, entries, log: Callable[[str], None]) -> int:
    """Apply journal entries through the same calls as live reports; return how many."""
    applied = 0
    for number, entry in enumerate(entries, start=2):
        op = entry.get('op')
        if op == 'report' and entry.get('kind') in (NODE, HYPERARC):
            name, scope, agent = (entry.get(key) for key in ('name', 'graph', 'agent'))
            # A hand-edited line can hold anything JSON can; the planner takes strings.
            if not isinstance(name, str) or not all(
                    value is None or isinstance(value, str) for value in (scope, agent)):
                log(f'journal line {number}: {excerpt(json.dumps(entry))} has a name, graph '
                    'or agent that is not a string; skipped')
                continue
            if agent is not None and agent not in planner.agents.agents:
                # Who did it is a record, not part of the state: an agent that left the
                # agents file since must not make the state diverge from what was accepted.
                log(f'journal line {number}: agent {agent!r} is no longer known; the report '
                    'is replayed without it')
                agent = None
            outcome = planner.report(entry['kind'], name, scope, agent)
            if not outcome.accepted:
                log(f'journal line {number}: {entry.get("kind")} {entry.get("name")} was '
                    f'not accepted on replay ({outcome.reason}); skipped')
                continue
        elif op == FAILED:
            name, scope, agent, reason = (entry.get(key) for key in (
                'name', 'graph', 'agent', 'reason'))
            if not isinstance(name, str) or not all(
                    value is None or isinstance(value, str)
                    for value in (scope, agent, reason)):
                log(f'journal line {number}: a failure whose name, graph, agent or reason is '
                    'not a string; skipped')
                continue
            if agent is not None and agent not in planner.agents.agents:
                agent = None
            outcome = planner.report_failure(name, scope, agent, reason or '')
            if not outcome.accepted:
                log(f'journal line {number}: failure of {name} was not accepted on replay '
                    f'({outcome.reason}); skipped')
                continue
        elif op == AVAILABILITY:
            agent, available = entry.get('agent'), entry.get('available')
            reason = entry.get('reason') or ''
            if not isinstance(agent, str) or not isinstance(available, bool) or \
                    not isinstance(reason, str) or agent not in planner.agents.agents:
                log(f'journal line {number}: an availability change for an unknown agent '
                    'or of the wrong form; skipped')
                continue
            planner.set_availability(agent, available, reason)
        elif op == 'undo':
            planner.undo()
        elif op == 'reset':
            planner.reset()
        else:
            log(f'journal line {number}: unknown entry {entry!r}; skipped')
            continue
        applied += 1
    return applied


def _malformed(kind: str, payload: Union[str, bytes], err: Exception) -> Outcome:
    text = payload[:200] if isinstance(payload, str) else payload[:200].decode(
        'utf-8', 'replace')
    return Outcome.rejected(kind, excerpt(text), None, Rejection(
        Code.MALFORMED, f'malformed report: {err}'))


def _refused(outcome: Outcome, journal_error: Optional[str]) -> Outcome:
    """An accepted report the journal could not keep: refused, as if never applied."""
    return outcome.refused(Rejection(Code.JOURNAL_ERROR, 'refused: the journal cannot be '
                                     f'written ({journal_error}); progress would be lost'))
