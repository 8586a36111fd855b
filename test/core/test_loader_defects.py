"""SPEC 1: every defect class of a graph file, found at once, located, explained; warnings;
the format's extensions; exact costs."""
from __future__ import annotations

from fractions import Fraction
import functools
import os
import re

import pytest

from andor_planner.core.graph import check_graph, load_graph
from andor_planner.core.planner import HYPERARC, NODE, Planner
from andor_planner.core.problems import GraphLoadError

from planner_snapshots import SHARED, write_file

GOOD = '''\
G 3 r
r 0
a 1
b 2
h0 2 r 1 -
a
b
'''


@pytest.fixture
def write_graph(tmp_path):
    """``write_graph('Name.txt', text)`` writes a graph file into tmp_path."""
    return functools.partial(write_file, tmp_path)


def errors_of(path: str) -> list:
    """The errors of a broken file; it must not load, not even partly."""
    graph, problems = check_graph(path)
    assert graph is None
    with pytest.raises(GraphLoadError) as raised:
        load_graph(path)
    errors = [p for p in problems if p.is_error]
    assert errors and list(raised.value.problems) == problems
    for p in errors:
        assert str(p).startswith(f'{p.file}:{p.line}:{p.column}: error: ') or p.line == 0
    return errors


def the_error(path: str):
    errors = errors_of(path)
    assert len(errors) == 1, [str(e) for e in errors]
    return errors[0]


def warnings_of(path: str) -> list:
    graph = load_graph(path)
    return list(graph.warnings)


def at(problem, path: str, line: int, column: int) -> None:
    assert (problem.file, problem.line, problem.column) == (path, line, column), str(problem)


# ----------------------------------------------------------------------------------------
# errors, one class at a time
def test_missing_top_file_names_the_path(tmp_path):
    path = str(tmp_path / 'Nowhere.txt')
    e = the_error(path)
    at(e, path, 0, 0)
    assert 'cannot read' in e.message and 'No such file' in e.message


def test_unreadable_file(tmp_path):
    folder = tmp_path / 'Graph.txt'
    folder.mkdir()
    e = the_error(str(folder))
    assert 'cannot read' in e.message


@pytest.mark.skipif(not os.path.exists('/dev/zero'), reason='needs /dev/zero')
def test_endless_file_is_refused_not_read_forever():
    """A device or pipe has no size to check first; reading must still stop."""
    e = the_error('/dev/zero')
    assert e.file == '/dev/zero' and 'more than the limit' in e.message


def test_missing_lower_file_lists_every_path_tried(write_graph, tmp_path):
    top = write_graph('sub/Top.txt', '''
        Top 3 r
        r 0
        a 0
        b 0
        h1 2 r 1 Door
        a
        b
    ''')
    e = the_error(top)
    at(e, top, 5, 10)
    assert "'Door'" in e.message and 'not found' in e.message
    for tried in (tmp_path / 'sub' / 'Door.txt', tmp_path / 'sub' / 'Door'):
        assert str(tried) in e.message
    assert 'write "-"' in e.message


def test_missing_lower_file_from_a_lower_folder_lists_both_folders(write_graph, tmp_path):
    top = write_graph('Top.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 1 Cab/Door'))
    door = write_graph('Cab/Door.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 1 Hinge'))
    e = the_error(top)
    at(e, door, 5, 10)
    assert str(tmp_path / 'Cab' / 'Hinge.txt') in e.message
    assert str(tmp_path / 'Hinge.txt') in e.message


def test_not_utf8_and_nul_bytes(tmp_path):
    path = tmp_path / 'Bin.txt'
    path.write_bytes(b'G 1 r\nr 0\n\xff\xfe junk\n')
    e = the_error(str(path))
    assert (e.line, e.column) == (3, 1) and 'not UTF-8' in e.message
    path.write_bytes(b'G 1 r\nr 0 \x00\n')
    e = the_error(str(path))
    assert e.line == 2 and 'NUL' in e.message


def test_empty_file_and_incomplete_header(write_graph):
    empty = write_graph('Empty.txt', '# only a comment\n\n')
    assert 'empty' in the_error(empty).message
    short = write_graph('Short.txt', 'G 3\n')
    e = the_error(short)
    at(e, short, 1, 1)
    assert 'header is incomplete' in e.message and 'GRAPH_NAME NUM_NODES ROOT_NAME' in \
        e.message


def test_root_not_declared(write_graph):
    path = write_graph('G.txt', GOOD.replace('G 3 r', 'G 3 root'))
    e = the_error(path)
    at(e, path, 1, 5)
    assert "root 'root'" in e.message and 'not declared' in e.message
    assert 'root 0' in e.message          # how to fix it


def test_undeclared_parent(write_graph):
    path = write_graph('G.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 rr 1 -'))
    e = the_error(path)
    at(e, path, 5, 6)
    assert "parent 'rr'" in e.message and 'not a declared node' in e.message
    assert "did you mean 'r'" in e.message


def test_undeclared_child(write_graph):
    path = write_graph('G.txt', GOOD.replace('a\nb\n', 'a\nbee\n'))
    e = the_error(path)
    at(e, path, 7, 1)
    assert "child 'bee'" in e.message and 'not a declared node' in e.message


def test_colon_in_a_name_is_refused(write_graph):
    # ':' separates scopes (G:h0:Lower) and next_action's scope:name.
    path = write_graph('G.txt', GOOD.replace('h0 2 r 1 -', 'h:0 2 r 1 -'))
    e = the_error(path)
    at(e, path, 5, 1)
    assert "hyper-arc name 'h:0'" in e.message and 'separates graph scopes' in e.message


def test_duplicate_node(write_graph):
    path = write_graph('G.txt', '''
        G 3 r
        r 0
        a 1
        a 2
        h0 1 r 1 -
        a
    ''')
    e = the_error(path)
    at(e, path, 4, 1)
    assert "node 'a' is declared twice" in e.message and 'line 3' in e.message


def test_duplicate_arc(write_graph):
    path = write_graph('G.txt', GOOD + 'h0 1 r 3 -\na\n')
    e = the_error(path)
    at(e, path, 8, 1)
    assert "hyper-arc 'h0' is declared twice" in e.message and 'line 5' in e.message


def test_fewer_nodes_than_declared(write_graph):
    path = write_graph('G.txt', GOOD.replace('G 3 r', 'G 4 r'))
    e = the_error(path)
    at(e, path, 1, 3)
    assert 'declares 4 nodes but only 3' in e.message and 'line 5' in e.message


def test_more_nodes_than_declared(write_graph):
    path = write_graph('G.txt', GOOD.replace('G 3 r', 'G 2 r'))
    e = the_error(path)
    at(e, path, 1, 3)
    assert 'declares 2 nodes but 3 are listed' in e.message
    assert 'set the count to 3' in e.message


def test_fewer_children_than_declared(write_graph):
    path = write_graph('G.txt', GOOD.replace('h0 2 r 1 -', 'h0 3 r 1 -')
                       + 'h1 1 r 2 -\na\n')
    e = the_error(path)
    at(e, path, 5, 4)
    assert "'h0' declares 3 children but 2 are listed" in e.message and 'line 8' in e.message


def test_more_children_than_declared(write_graph):
    path = write_graph('G.txt', GOOD.replace('h0 2 r 1 -', 'h0 1 r 1 -'))
    e = the_error(path)
    at(e, path, 5, 4)
    assert "'h0' declares 1 children but 2 are listed" in e.message


def test_non_number_cost(write_graph):
    text = GOOD.replace('a 1', 'a one').replace('h0 2 r 1 -', 'h0 2 r 1,5 -')
    path = write_graph('G.txt', text)
    first, second = errors_of(path)
    at(first, path, 3, 3)
    assert "node 'a' has cost 'one', which is not a number" in first.message
    at(second, path, 5, 8)
    assert "hyper-arc 'h0' has cost '1,5', which is not a number" in second.message


def test_negative_cost(write_graph):
    path = write_graph('G.txt', GOOD.replace('b 2', 'b -2'))
    e = the_error(path)
    at(e, path, 4, 3)
    assert "negative cost '-2'" in e.message and '>= 0' in e.message


def test_legacy_four_field_arc_header(write_graph):
    path = write_graph('G.txt', '''
        G 3 r
        r 0
        a 1
        b 2
        h0 1 a 1
        b
        h1 1 r 2
        a
    ''')
    e = the_error(path)
    at(e, path, 5, 1)
    assert 'legacy' in e.message and '4 fields' in e.message and 'lines) 5, 7' in \
        e.message.replace('line(s)', 'lines)')
    assert 'add " -" after the cost' in e.message and '"h0 1 a 1 -"' in e.message


def test_cycle_is_printed(write_graph):
    path = write_graph('G.txt', '''
        G 4 r
        r 0
        a 0
        b 0
        c 0
        h1 1 r 1 -
        a
        h3 1 a 1 -
        b
        h7 1 b 1 -
        a
        h8 1 r 1 -
        c
    ''')
    e = the_error(path)
    at(e, path, 8, 1)                  # the first arc on the cycle
    cycle = re.search(r'cycle: ([^\s;]+(?: -> [^\s;]+)+)', e.message).group(1).split(' -> ')
    assert cycle[0] == cycle[-1] and sorted(set(cycle)) == ['a', 'b', 'h3', 'h7']
    # Each "x -> h -> y" step is one hyper-arc of the file, read either way.
    arcs = {'h3': ('a', 'b'), 'h7': ('b', 'a')}
    steps = [(cycle[i], cycle[i + 1], cycle[i + 2]) for i in range(0, len(cycle) - 2, 2)]
    assert all(arcs[h] in ((x, y), (y, x)) for x, h, y in steps)
    assert len({(arcs[h] == (x, y)) for x, h, y in steps}) == 1   # one direction throughout


def test_arc_with_its_parent_as_child(write_graph):
    path = write_graph('G.txt', GOOD.replace('a\nb\n', 'a\nr\n'))
    e = the_error(path)
    at(e, path, 7, 1)
    assert 'cycle: r -> h0 -> r' in e.message


def test_lower_graph_that_includes_itself(write_graph):
    top = write_graph('Top.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 1 Sub'))
    sub = write_graph('Sub.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 1 Deeper'))
    deeper = write_graph('Deeper.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 1 Sub.txt'))
    e = the_error(top)
    at(e, deeper, 5, 10)
    assert 'includes itself' in e.message
    assert f'{sub} (h0) -> {deeper} (h0) -> {sub}' in e.message


def test_graph_that_refines_itself_directly(write_graph):
    path = write_graph('Self.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 1 Self'))
    e = the_error(path)
    at(e, path, 5, 10)
    assert f'includes itself: {path} (h0) -> {path}' in e.message


def test_trailing_partial_arc(write_graph):
    header = write_graph('G1.txt', GOOD + 'h1 2 r\n')
    e = the_error(header)
    at(e, header, 8, 1)
    assert "ends inside a hyper-arc header starting with 'h1'" in e.message
    children = write_graph('G2.txt', GOOD + 'h1 2 r 1 -\na\n')
    e = the_error(children)
    at(e, children, 8, 1)
    assert "ends inside hyper-arc 'h1'" in e.message and 'declares 2 children but only 1' \
        in e.message


def test_every_problem_of_a_file_at_once(write_graph):
    path = write_graph('G.txt', '''
        G 5 r
        r 0
        a x
        b -1
        b 2
        h0 2 r 1 -
        a
        zz
        h1 1 nowhere 1 -
        a
    ''')
    found = {(e.line, e.column) for e in errors_of(path)}
    assert {(3, 3), (4, 3), (5, 1), (8, 1), (9, 6)} <= found
    assert (1, 3) in found      # 4 nodes listed, 5 declared


def test_problems_in_several_files_at_once(write_graph):
    text = GOOD.replace('a 1', 'a ?').replace('h0 2 r 1 -', 'h0 2 r 1 Low')
    top = write_graph('Top.txt', text)
    low = write_graph('Low.txt', GOOD.replace('G 3 r', 'G 3 q'))
    files = {(e.file, e.line) for e in errors_of(top)}
    assert files == {(top, 3), (low, 1)}


# ----------------------------------------------------------------------------------------
# warnings: the graph loads
def test_warning_unreachable_node(write_graph):
    path = write_graph('G.txt', GOOD.replace('G 3 r', 'G 4 r').replace('b 2\n', 'b 2\nz 0\n'))
    (w,) = warnings_of(path)
    at(w, path, 5, 1)
    assert w.severity == 'warning' and "node 'z' is not reachable from the root 'r'" in \
        w.message


def test_warning_node_needed_twice_in_one_solution(write_graph):
    path = write_graph('Shared.txt', SHARED)
    (w,) = warnings_of(path)
    at(w, path, 6, 1)
    assert "node 'c' can be needed twice" in w.message and "'h1'" in w.message
    # And it is what the warning says: consuming c for one side leaves the root unreachable.
    planner = Planner(load_graph(path))
    planner.report_many([(NODE, 'c'), (HYPERARC, 'h2'), (NODE, 'a')])
    assert planner.dead_end and 'c' in planner.dead_end_reason()


def test_no_warning_for_a_shared_node_in_alternatives(write_graph):
    """Two OR alternatives may share a child: only one of them is in a solution."""
    path = write_graph('G.txt', '''
        G 3 r
        r 0
        a 0
        b 0
        h1 1 r 1 -
        a
        h2 2 r 1 -
        a
        b
    ''')
    assert warnings_of(path) == []


def test_warning_refined_arc_cost_differs_from_its_lower_graph(write_graph):
    top = write_graph('Top.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 7 Low'))
    write_graph('Low.txt', '''
        Low 3 s
        s 0
        x 0
        y 0
        h0 2 s 1.5 -
        x
        y
        h1 1 s 1 -
        x
    ''')
    (w,) = warnings_of(top)
    at(w, top, 5, 8)
    assert "'h0' has cost 7 in the file" in w.message and 'costs 1 at best' in w.message
    # The file's number is not used: r 0 + a 1 + b 2 + lower graph 1.
    assert Planner(load_graph(top), lower_leaves='report').remaining_cost == 4


def test_no_warning_when_the_refined_cost_matches(write_graph):
    top = write_graph('Top.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 2.5 Low'))
    write_graph('Low.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 2.5 -').replace(
        'a 1', 'a 0').replace('b 2', 'b 0'))
    assert warnings_of(top) == []


def test_refined_cost_warning_prints_whole_numbers_as_integers(write_graph):
    top = write_graph('Top.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 9 Low'))
    write_graph('Low.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 1.5 -').replace(
        'a 1', 'a 0.5').replace('b 2', 'b 0'))
    (w,) = warnings_of(top)
    assert 'costs 2 at best' in w.message, w.message


# ----------------------------------------------------------------------------------------
# extensions of the format
def test_comments_blank_lines_and_free_line_breaks(write_graph):
    plain = load_graph(write_graph('Plain.txt', GOOD))
    commented = load_graph(write_graph('Commented.txt', '''
        # The graph: a header, nodes, arcs.

        G 3 r        # three nodes
        r 0
        a 1   # first

        b 2
        # arcs follow
        h0 2 r 1 - a b
    '''))
    assert [(n.name, n.cost) for n in commented.nodes] == [
        (n.name, n.cost) for n in plain.nodes]
    assert [(a.name, a.children) for a in commented.arcs] == [
        (a.name, a.children) for a in plain.arcs]


def test_lower_name_with_or_without_txt(write_graph):
    for spelled in ('Low', 'Low.txt'):
        top = write_graph(f'Top_{spelled}.txt', GOOD.replace('h0 2 r 1 -',
                                                             f'h0 2 r 1 {spelled}'))
        write_graph('Low.txt', GOOD.replace('G 3', 'Low 3'))
        graph = load_graph(top)
        assert [i.scope for i in graph.instances] == ['G', 'G:h0:Low']


def test_lower_file_next_to_the_including_file_first_then_the_top_folder(
        write_graph, tmp_path):
    top = write_graph('Top.txt', GOOD.replace('h0 2 r 1 -', 'h0 2 r 1 WallCabinet/Door'))
    write_graph('WallCabinet/Door.txt', GOOD.replace('G 3', 'Door 3').replace(
        'h0 2 r 1 -', 'h0 2 r 1 Hinge'))
    write_graph('Hinge.txt', GOOD.replace('G 3', 'TopHinge 3'))
    graph = load_graph(top)
    assert [i.scope for i in graph.instances] == [
        'G', 'G:h0:Door', 'G:h0:Door:h0:TopHinge']
    assert graph.instances[2].file == str(tmp_path / 'Hinge.txt')
    write_graph('WallCabinet/Hinge.txt', GOOD.replace('G 3', 'NearHinge 3'))
    graph = load_graph(top)
    assert graph.instances[2].scope == 'G:h0:Door:h0:NearHinge'
    assert graph.instances[2].file == str(tmp_path / 'WallCabinet' / 'Hinge.txt')
    assert graph.depth == 3


def test_one_instance_per_referencing_arc(write_graph):
    top = write_graph('Top.txt', '''
        Top 4 r
        r 0
        a 0
        b 0
        c 0
        h1 1 a 1 Low
        c
        h2 1 b 1 Low
        c
        h3 2 r 1 Low
        a
        b
    ''')
    write_graph('Low.txt', GOOD)
    graph = load_graph(top)
    assert [i.scope for i in graph.instances[1:]] == ['Top:h1:G', 'Top:h2:G', 'Top:h3:G']
    assert len(graph.nodes) == 4 + 3 * 3


# ----------------------------------------------------------------------------------------
# costs are exact
def test_costs_stay_exact(write_graph):
    graph = load_graph(write_graph('G.txt', '''
        G 4 r
        r 0.1
        a 2
        b 0.2
        c .5
        h0 1 r 3. -
        a
        h1 2 r 0.25 -
        b
        c
    '''))
    costs = {n.name: n.cost for n in graph.nodes}
    assert costs == {'r': Fraction(1, 10), 'a': 2, 'b': Fraction(1, 5), 'c': Fraction(1, 2)}
    assert type(costs['a']) is int and type(graph.arcs[0].cost) is int
    assert graph.arcs[1].cost == Fraction(1, 4)
    planner = Planner(graph)
    # 0.1 + 0.25 + 0.2 + 0.5 = 1.05 exactly (in floats it is 1.0500000000000000444).
    assert planner.remaining_cost == Fraction(105, 100)


def test_large_costs_do_not_wrap(write_graph):
    """The reference sends costs as int8 in some versions: 130 became -126 and won."""
    path = write_graph('G.txt', '''
        G 3 r
        r 0
        a 0
        b 0
        expensive 1 r 200 -
        a
        cheap 1 r 130 -
        b
        huge 1 r 100000000000000000000 -
        a
    ''')
    planner = Planner(load_graph(path))
    assert planner.remaining_cost == 130
    planner.report_many([(NODE, 'a'), (NODE, 'b')])
    costs = {i.name: c for i, c in planner.feasible() if i.kind == HYPERARC}
    assert costs == {'expensive': 200, 'cheap': 130, 'huge': 10 ** 20}
    assert min(costs, key=costs.get) == 'cheap'
    assert [s.name for s in planner.plan()] == ['cheap', 'r']


def write_chain(folder, depth: int) -> str:
    """L0 refined by L1 refined by ... L<depth-1>: a hierarchy `depth` levels deep."""
    for i in range(depth):
        lower = f'L{i + 1}' if i + 1 < depth else '-'
        (folder / f'L{i}.txt').write_text(f'G{i} 2 r\nr 0\nx 0\nh 1 r 1 {lower}\nx\n')
    return str(folder / 'L0.txt')


def test_depth_is_unlimited_for_the_loader(tmp_path):
    """Deeper than Python's recursion limit (1000): no RecursionError, a loaded graph."""
    depth = 1100
    graph, problems = check_graph(write_chain(tmp_path, depth))
    assert problems == [] and graph.depth == depth and len(graph.instances) == depth
    deepest = graph.instances[-1]
    assert deepest.scope == ':'.join(['G0'] + [f'h:G{i}' for i in range(1, depth)])
    assert deepest.depth == depth - 1


def test_utf8_byte_order_mark_is_not_part_of_the_graph_name(tmp_path):
    """Windows editors may start a UTF-8 file with a BOM; the graph's scope must still be
    the name the user wrote, or every scoped report would be refused."""
    bom = '\ufeff'.encode()
    (tmp_path / 'Top.txt').write_bytes(bom + GOOD.replace('h0 2 r 1 -', 'h0 2 r 1 Low')
                                       .encode())
    (tmp_path / 'Low.txt').write_bytes(bom + GOOD.replace('G 3', 'Low 3').encode())
    graph = load_graph(str(tmp_path / 'Top.txt'))
    assert [i.scope for i in graph.instances] == ['G', 'G:h0:Low']
    (tmp_path / 'Bad.txt').write_bytes(bom + GOOD.replace('G 3 r', 'G 3 q').encode())
    e = the_error(str(tmp_path / 'Bad.txt'))
    assert (e.line, e.column) == (1, 5)
    (tmp_path / 'Bin.txt').write_bytes(bom + b'G 1 r\nr \xff\n')
    e = the_error(str(tmp_path / 'Bin.txt'))
    assert (e.line, e.column) == (2, 3) and 'not UTF-8' in e.message
