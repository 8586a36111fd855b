"""No word of a graph file that did not load in what the planner node says: every problem's
`without_words()` (the node's rendering: parameter replies, graph_refused, /rosout) leaves
out every word of the file, whatever its first line looks like; `message` (what `andor
validate` shows the one who runs it) still quotes them."""
from __future__ import annotations

import os

import pytest

from andor_planner.core.graph import check_graph
from andor_planner.core.problems import HIDDEN_WORD

#: Files whose words are all secrets (S_...), each broken in another way; the header looks
#: like a graph's in all of them.
BROKEN = {
    'creds': 'creds 2 S_ROOT\nS_AWS_KEY S_AKIAEXAMPLE\nS_password S_hunter2\n',
    'header_only': 'S_creds 2 S_s3cr3t_ROOT\n',
    'undeclared_root': 'S_top 1 S_root\nS_node 0\n',
    'duplicate': 'S_top 2 S_root\nS_root 0\nS_root 0\n',
    'undeclared_child': 'S_top 1 S_root\nS_root 0\nS_arc 1 S_root 1 -\nS_child\n',
    'cycle': 'S_top 1 S_root\nS_root 0\nS_arc 1 S_root 1 -\nS_root\n',
    'legacy': 'S_top 2 S_root\nS_root 0\nS_leaf 0\nS_arc 1 S_root 1\nS_leaf\n',
    'too_many_nodes': 'S_top 1 S_root\nS_root 0\nS_more 0\n',
    'children_count': 'S_top 2 S_root\nS_root 0\nS_leaf 0\nS_arc 3 S_root 1 -\nS_leaf\n',
    'colon': 'S_top 1 S_ro:ot\nS_ro:ot 0\n',
    'bad_header_count': 'S_top S_x S_root\n',
    'broken_arc': 'S_top 2 S_root\nS_root 0\nS_leaf 0\nS_arc S_x S_root\nS_leaf\n',
    'lower_missing': 'S_top 2 S_root\nS_root 0\nS_leaf 0\nS_arc 1 S_root 1 S_lowerfile\n'
                     'S_leaf\n',
    'lower_itself': 'S_top 2 S_root\nS_root 0\nS_leaf 0\nS_arc 1 S_root 1 lower_itself\n'
                    'S_leaf\n',
}


@pytest.mark.parametrize('name', sorted(BROKEN))
def test_what_the_node_says_of_a_broken_file_quotes_none_of_its_words(tmp_path, name):
    path = tmp_path / name
    path.write_text(BROKEN[name])
    (tmp_path / 'lower_itself.txt').write_text(BROKEN['lower_itself'])
    graph, problems = check_graph(str(path))
    errors = [p for p in problems if p.is_error]
    assert graph is None and errors, name
    for problem in errors:
        said = problem.without_words()
        assert 'S_' not in said.replace(str(tmp_path), ''), said
        assert said.startswith(f'{tmp_path}{os.sep}'), said


def test_the_command_line_rendering_still_quotes_the_word_and_the_node_says_where():
    import tempfile
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, 'creds')
        with open(path, 'w', encoding='utf-8') as stream:
            stream.write(BROKEN['header_only'])
        _, problems = check_graph(path)
    root = next(p for p in problems if 'root' in p.message)
    assert "the root 'S_s3cr3t_ROOT' named in the header" in root.message
    assert root.without_words() == (
        f'{path}:1:11: error: the root {HIDDEN_WORD} named in the header is not declared as '
        f'a node; add "{HIDDEN_WORD}" to the node list')
