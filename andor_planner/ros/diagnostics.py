"""The planner's health as a diagnostic_msgs/DiagnosticStatus (one per /diagnostics message).

What the node counts itself (reports since it started, across reset, undo and graph
switches) is in `answers.ReportCounts`; the rest is read from the session.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from ..core.session import Session
from .answers import ReportCounts


#: Blocked hyper-arcs named one by one in the diagnostics; the others are counted.
BLOCKED_LISTED = 10


def planner_status(node_name: str, session: Session, graph_file: str, counts: ReportCounts,
                   queued: int, graph_loading: str = '',
                   answer_waits: tuple[int, float, bool] = (0, 0.0, False)
                   ) -> DiagnosticStatus:
    """OK while running or solved, WARN at a dead end, ERROR when the journal cannot be
    written; the values say the rest (see docs/ros_interface.md). `graph_loading`: the
    file of a run-time graph switch being loaded ('' when none); `answer_waits`: how often
    and how long (s) the answers waited for slow subscribers of ~/events, and whether they
    wait now."""
    planner = session.planner
    if session.journal_error:
        level = DiagnosticStatus.ERROR
        message = f'journal cannot be written: {session.journal_error}'
    elif planner.dead_end:
        level, message = DiagnosticStatus.WARN, f'dead end: {planner.dead_end_reason()}'
    elif planner.solved:
        level, message = DiagnosticStatus.OK, 'solved'
    else:
        level = DiagnosticStatus.OK
        message = f'running: {planner.accepted_count} report(s) accepted'
    blocked = planner.failed_arc_ids()
    away = planner.unavailable_agents
    if not planner.solved and (blocked or away) and level == DiagnosticStatus.OK:
        # Still running, but around something: worth a look from whoever watches.
        level = DiagnosticStatus.WARN
        message += (f'; {len(blocked)} hyper-arc(s) blocked by failures' if blocked else '') \
            + (f'; unavailable: {", ".join(away)}' if away else '')
    values = {
        'graph_loaded': 'true',
        'graph_file': graph_file,
        'graph_loading': graph_loading,
        'graph': planner.graph.top.scope,
        'revision': planner.revision,
        'solved': planner.solved,
        'dead_end': planner.dead_end,
        'dead_end_reason': planner.dead_end_reason() or '',
        'remaining_cost': planner.remaining_cost,
        'accepted_reports': counts.accepted,
        'accepted_reports_this_run': planner.accepted_count,
        'rejected_reports': counts.rejected,
        'journal_file': session.journal_file or '',
        'journal_error': session.journal_error or '',
        'queued_reports': queued,
        'answer_waits': answer_waits[0],
        'answer_wait_seconds': f'{answer_waits[1]:.3f}',
        'answers_waiting': answer_waits[2],
        'blocked_hyperarcs': ', '.join(planner.arc_item(a).scoped_name
                                       for a in blocked[:BLOCKED_LISTED])
        + (f' and {len(blocked) - BLOCKED_LISTED} more' if len(blocked) > BLOCKED_LISTED
           else ''),
        'failed_reports': sum(planner.arc_failures(a) for a in blocked),
        'unavailable_agents': ', '.join(f'{agent} ({why})' if why else agent
                                        for agent, why in away.items()),
    }
    return DiagnosticStatus(
        level=level, name=f'{node_name}: task planner', hardware_id=planner.graph.top.scope,
        message=message, values=[KeyValue(key=k, value=_value(v)) for k, v in values.items()])


def _value(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return '' if value is None else str(value)
