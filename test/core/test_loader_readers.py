"""The loader's fast paths give what the general ones give.

A file laid out one record per line is read without token records, its words' positions
worked out only for messages, and its name indexes answer without a key per item; each of
these must be indistinguishable from the general parser, the tokenizer and plain dicts.
"""
from __future__ import annotations

import random

from andor_planner.core import graph_file
from andor_planner.core.generate import connection_graph, flat_table, hierarchical_table
from andor_planner.core.graph import load_graph
from andor_planner.core.graph_file import (_Parser, _read_one_record_per_line,
                                           check_description, tokenize, WordPlaces)
from test_loader_fuzz import mutate, SMALL

COLUMNS = ('name', 'root', 'node_names', 'node_costs', 'arc_names', 'arc_parents',
           'arc_costs', 'arc_lowers', 'arc_children')


def _as_read(desc) -> dict:
    """What a description says, with the type of every cost (2 and 2.0 must not mix)."""
    said = {column: getattr(desc, column) for column in COLUMNS}
    said['cost types'] = [type(c) for c in desc.node_costs + desc.arc_costs]
    return said


def _problems(desc) -> list:
    problems: list = []
    check_description(desc, problems)
    return [(p.severity, p.file, p.line, p.column, p.message) for p in problems]


def _texts(rng: random.Random):
    """Files in the usual layout, the same with other line breaks, and mutants of both."""
    bases = [flat_table(3), hierarchical_table(4), connection_graph(), SMALL]
    for text in bases:
        yield text
        yield text.replace('\n', '\r\n')
        yield '\n\n'.join(line + '   # note' for line in text.split('\n'))
        yield ' '.join(text.split())
    for _ in range(1500):
        data = rng.choice(bases).encode()
        for _ in range(rng.randint(1, 3)):
            data = mutate(data, rng)
        yield data.decode('utf-8', 'replace')


def test_a_file_the_fast_reader_takes_reads_the_same_with_the_general_parser():
    rng = random.Random('readers')
    taken = declined = 0
    for text in _texts(rng):
        fast = _read_one_record_per_line(text, 'g.txt')
        if fast is None:
            declined += 1
            continue
        taken += 1
        parser = _Parser(text, 'g.txt')
        general = parser.parse()
        assert parser.problems == [], text
        assert _as_read(fast) == _as_read(general), text
        assert _problems(fast) == _problems(general), text
        words = len(tokenize(text)[0])
        assert [fast.token(i) for i in range(words)] == [
            general.token(i) for i in range(words)], text
    # Both paths were taken often: the layouts and mutations reach each.
    assert taken > 100 and declined > 300, (taken, declined)


def test_word_places_are_the_tokenizers(monkeypatch):
    rng = random.Random('places')
    pieces = ['a', 'bb', 'c#d', ' ', ' ', '\t', '\n', '\n', '#', '\r', '\x0b', '\x0c',
              '\u00a0', '\u2028', '\u00e9']
    for block in (1, 7, 16384):
        monkeypatch.setattr(WordPlaces, 'BLOCK', block)
        for _ in range(400):
            text = ''.join(rng.choice(pieces) for _ in range(rng.randint(0, 120)))
            tokens, _ = tokenize(text)
            places = WordPlaces(text)
            order = list(range(len(tokens)))
            rng.shuffle(order)
            for i in order:
                assert places.token(i) == tokens[i], (text, i)


def _expected_indexes(graph):
    """The name indexes as dicts, built the plain way from the records."""
    node_index, arc_index, nodes_by_name, arcs_by_name = {}, {}, {}, {}
    for inst in graph.instances:
        for n in inst.nodes:
            node_index[(inst.scope, graph.nodes[n].name)] = n
            nodes_by_name.setdefault(graph.nodes[n].name, []).append(n)
        for a in inst.arcs:
            arc_index[(inst.scope, graph.arcs[a].name)] = a
            arcs_by_name.setdefault(graph.arcs[a].name, []).append(a)
    return node_index, arc_index, nodes_by_name, arcs_by_name


def test_name_indexes_answer_as_dicts(tmp_path):
    (tmp_path / 'TableAssembly.txt').write_text(hierarchical_table(5))
    (tmp_path / 'basic_connection.txt').write_text(connection_graph())
    (tmp_path / 'flat.txt').write_text(flat_table(4))
    for top in ('TableAssembly.txt', 'flat.txt'):
        graph = load_graph(str(tmp_path / top))
        indexes = (graph.node_index, graph.arc_index, graph.nodes_by_name,
                   graph.arcs_by_name)
        for index, expected in zip(indexes, _expected_indexes(graph)):
            assert list(index.items()) == list(expected.items())
            assert len(index) == len(expected) and index == expected
            for key in expected:
                assert key in index and index[key] == expected[key]
                assert index.get(key) == expected[key]
        for missing in [('nowhere', 'Leg1_T'), (graph.top.scope, 'nothing'), ('x',),
                        (graph.top.scope,), 'Leg1_T', 3, (1, 2)]:
            assert graph.node_index.get(missing) is None and missing not in graph.arc_index
        assert graph.nodes_by_name.get('nothing', 'default') == 'default'
        assert 'nothing' not in graph.arcs_by_name


def test_a_file_in_another_layout_goes_to_the_general_parser():
    """A node's cost on a line of its own: the fast reader declines, the general parser
    reads it (line breaks carry no meaning in the grammar)."""
    text = 'G 2 r\nr 0\na\n0\nh 1 r 1 -\na\n'
    assert graph_file._read_one_record_per_line(text, 'g.txt') is None
    desc, problems = graph_file.parse_graph_text(text, 'g.txt')
    assert desc is not None and problems == []
    assert desc.node_names == ['r', 'a'] and desc.arc_token(0).line == 5
