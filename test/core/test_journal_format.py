"""The journal's format, in journal.py alone: typed entries and header both ways, the
version 1 journals still read, the one compatibility check, and the lines it cannot read
(other versions, damaged headers, lines nested deeper than any of ours)."""
from __future__ import annotations

import json

import pytest

from andor_planner.core.agents import AgentConfig
from andor_planner.core.generate import write_table
from andor_planner.core.graph import load_graph
from andor_planner.core.journal import (decode_entry, decode_header, encode_entry,
                                        encode_header, GraphEntry, GraphRef, JournalDamaged,
                                        JournalHeader, KNOWN_VERSIONS, PlannerOptions,
                                        read_journal, replay, ReportEntry, ResetEntry,
                                        SCHEMA_JOURNAL, UndoEntry, UnreadableEntry)
from andor_planner.core.planner import HYPERARC, NODE, Planner
from andor_planner.core.session import Session

from planner_snapshots import snapshot

ONE = GraphRef('TableAssembly', 'a' * 64, '/cell/one.txt')
TWO = GraphRef('Kitchen', 'b' * 64, '/cell/two.txt')


def header(**changes) -> JournalHeader:
    fields = dict(graph=ONE, options=PlannerOptions(), agents=AgentConfig(
        extra_agents=('left', 'right'), assign={'h1': 'left'}), started_with=ONE, segment=3)
    fields.update(changes)
    return JournalHeader(**fields)


def test_entries_and_header_go_both_ways():
    for entry in (ReportEntry(NODE, 'Leg1_T', 'TableAssembly', None),
                  ReportEntry(HYPERARC, 'h3', 'TableAssembly:h1:ConnectLegPlate', 'human'),
                  UndoEntry(), ResetEntry(), GraphEntry(TWO)):
        line = encode_entry(entry)
        assert line.endswith(b'\n') and b'\n' not in line[:-1]
        again = decode_entry(json.loads(line), 7, line.decode())
        assert again == entry and again.line == 7
    written = header()
    decoded = decode_header(json.loads(encode_header(written)), 'j:1')
    assert decoded == written and decoded.agents == written.agents
    assert decoded.graph.file == '/cell/one.txt' and decoded.segment == 3
    assert json.loads(encode_header(written))['schema'] == SCHEMA_JOURNAL


def test_a_version_1_journal_is_still_read_and_replayed(tmp_path):
    graph = load_graph(write_table(tmp_path, 1))
    journal = tmp_path / 'old.jsonl'
    journal.write_text('\n'.join(json.dumps(line) for line in [
        {'schema': 'andor_planner/journal/1', 'graph': graph.top.scope,
         'graph_hash': graph.content_hash, 'graph_file': graph.path,
         'options': {'auto_solve_parents': False, 'lower_leaves': 'auto'}},
        {'op': 'report', 'kind': 'node', 'graph': None, 'name': 'Plate_initPose',
         'agent': None},
        {'op': 'report', 'kind': 'node', 'graph': None, 'name': 'Leg1_T', 'agent': None},
        {'op': 'undo'}]) + '\n')
    contents = read_journal(str(journal))
    assert contents.header.version == 1 and contents.header.agents is None
    assert contents.mismatch(GraphRef.of(graph), PlannerOptions()) is None
    session = Session(graph, journal_file=str(journal))
    assert session.replayed == 3 and session.planner.accepted_count == 1
    assert session.submit(NODE, 'Leg1_T')[0].accepted      # appended to as it is
    session.close()
    assert json.loads(journal.read_text().splitlines()[0])['schema'] == \
        'andor_planner/journal/1'
    assert len(read_journal(str(journal)).entries) == 4


def test_the_one_compatibility_check_names_what_differs():
    contents = _contents(header())
    assert contents.mismatch(ONE, PlannerOptions()) is None
    other_graph = contents.mismatch(TWO, PlannerOptions())
    assert 'another graph' in other_graph and "'TableAssembly'" in other_graph \
        and "'Kitchen'" in other_graph
    other_options = contents.mismatch(ONE, PlannerOptions(lower_leaves='report'))
    assert 'lower_leaves auto, failures_to_block 1; this run has auto_solve_parents false, ' \
        'lower_leaves report' in other_options
    # After a run-time switch, the run is on the graph switched to.
    switched = _contents(header(), ReportEntry(NODE, 'x', None), GraphEntry(TWO),
                         ReportEntry(NODE, 'y', None))
    assert switched.graph == TWO and switched.mismatch(TWO, PlannerOptions()) is None
    assert [e.name for e in switched.run_entries] == ['y']


def _contents(head: JournalHeader, *entries):
    from andor_planner.core.journal import JournalContents
    return JournalContents(head, tuple(entries), (), None)


@pytest.mark.parametrize('schema', ['andor_planner/journal/3', 'andor_planner/journal/0',
                                    'andor_planner/journal/next'])
def test_another_format_version_says_so_and_lists_the_known_ones(tmp_path, schema):
    journal = tmp_path / 'j.jsonl'
    journal.write_text(json.dumps({'schema': schema}) + '\n')
    with pytest.raises(JournalDamaged) as raised:
        read_journal(str(journal))
    message = str(raised.value)
    assert 'another format version' in message and repr(schema) in message
    assert all(f'andor_planner/journal/{v}' in message for v in KNOWN_VERSIONS)
    assert 'not an andor_planner journal' not in message
    assert raised.value.aside_as == 'foreign'


@pytest.mark.parametrize('change, says', [
    ({'options': {'auto_solve_parents': False, 'lower_leaves': 'sometimes'}},
     "lower_leaves 'sometimes' is not one of auto, report"),
    ({'options': {'auto_solve_parents': 'yes', 'lower_leaves': 'auto'}},
     '"auto_solve_parents" must be true or false'),
    ({'options': None}, '"options" must be an object'),
    ({'graph_hash': 5}, '"graph_hash" must be a string'),
    ({'segment': True}, '"segment" must be an integer'),
    ({'agents': {'default': 'robot'}}, '"agents" must be a list'),
])
def test_a_damaged_header_is_named_not_a_traceback(tmp_path, change, says):
    line = json.loads(encode_header(header()))
    line.update(change)
    journal = tmp_path / 'j.jsonl'
    journal.write_text(json.dumps(line) + '\n')
    with pytest.raises(JournalDamaged, match='the journal header is damaged') as raised:
        read_journal(str(journal))
    assert says in str(raised.value)


def test_a_line_nested_100000_deep_is_damage_not_a_recursion_error(tmp_path):
    graph = load_graph(write_table(tmp_path, 1))
    journal = tmp_path / 'j.jsonl'
    session = Session(graph, journal_file=str(journal))
    session.submit(NODE, 'Plate_initPose')
    session.close()
    whole = journal.read_bytes()
    deep = b'[' * 100_000 + b']' * 100_000 + b'\n'
    for where in ('last line', 'middle'):
        journal.write_bytes(whole + deep + (b'{"op":"undo"}\n' if where == 'middle' else b''))
        with pytest.raises(JournalDamaged, match='nested more than 32 levels'):
            read_journal(str(journal))
    # A deep header too: not JSON we could read, so not ours.
    journal.write_bytes(b'{"schema":' * 50_000 + b'1' + b'}' * 50_000 + b'\n')
    with pytest.raises(JournalDamaged, match='nested more than'):
        read_journal(str(journal))


def test_unknown_and_mistyped_entries_are_skipped_with_a_bounded_reason(tmp_path):
    graph = load_graph(write_table(tmp_path, 1))
    planner = Planner(graph)
    huge = {'op': 'teleport', 'payload': 'x' * 100_000}
    entries = [decode_entry(huge, 2, json.dumps(huge)),
               decode_entry({'op': 'report', 'kind': 'node', 'name': ['a']}, 3, '{}'),
               ReportEntry(NODE, 'Plate_initPose', None, line=4)]
    assert isinstance(entries[0], UnreadableEntry) and len(entries[0].text) <= 60
    logs: list[str] = []
    assert replay(planner, entries, logs.append) == 1
    assert len(logs) == 2 and all('skipped' in line and len(line) < 200 for line in logs)
    expected = Planner(graph)
    expected.report(NODE, 'Plate_initPose')
    assert snapshot(planner) == snapshot(expected)


def test_failures_absences_and_the_first_revision_go_both_ways_and_outlive_a_switch():
    from andor_planner.core.journal import AvailabilityEntry, FailureEntry
    for entry in (FailureEntry('h2', 'TableAssembly:h1:ConnectLegPlate', 'robot', 'slipped'),
                  AvailabilityEntry('human', False, 'on a call')):
        assert decode_entry(json.loads(encode_entry(entry)), 4) == entry
    head = header(first_revision=41, unavailable=(('left', 'battery'),))
    assert decode_header(json.loads(encode_header(head)), 'x') == head
    # A switch whose new segment was never started: the absences before it still hold,
    # and the run goes on counting from the segment's first revision.
    contents = _contents(head, AvailabilityEntry('human', False, 'lunch'),
                         AvailabilityEntry('left', True), GraphEntry(TWO),
                         ReportEntry(NODE, 'x', None))
    assert contents.run_unavailable == {'human': 'lunch'}
    assert contents.run_first_revision == 41 + 3
