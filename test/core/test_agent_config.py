"""The one agent-override rule of the node and the command line: the agents file, with every
value given explicitly overriding it and None deferring to it."""
from __future__ import annotations

import os

import pytest

from andor_planner.core.agents import agent_config, AgentConfig, AgentsFileError
from andor_planner.core.graph import load_graph

GRAPHS = os.path.join(os.path.dirname(__file__), '..', '..', 'graphs')


@pytest.fixture
def agents_file(tmp_path) -> str:
    path = tmp_path / 'agents.yaml'
    path.write_text('agents: [left_arm, right_arm, operator]\ndefault: left_arm\n'
                    'human: operator\nhuman_suffix: _op\nassign:\n  h0: right_arm\n')
    return str(path)


def test_without_a_file_the_naming_convention_alone():
    assert agent_config() == AgentConfig()
    assert agent_config('', human_suffix='_person') == AgentConfig(human_suffix='_person')


def test_the_file_decides_what_is_left_at_none(agents_file):
    config = agent_config(agents_file)
    assert (config.default, config.human, config.human_suffix) == ('left_arm', 'operator',
                                                                   '_op')
    assert config.assign == {'h0': 'right_arm'}


def test_explicit_values_override_the_file(agents_file):
    config = agent_config(agents_file, human_suffix='_human', default='right_arm')
    assert (config.default, config.human, config.human_suffix) == ('right_arm', 'operator',
                                                                   '_human')


def test_an_override_is_checked_like_the_file(agents_file):
    with pytest.raises(AgentsFileError) as raised:
        agent_config(agents_file, human='somebody')
    assert 'agent(s) somebody are used but not listed' in str(raised.value)
    with pytest.raises(AgentsFileError) as raised:
        agent_config(default='two words', where='parameters')
    assert str(raised.value).startswith("parameters: agent name 'two words' must start")


def test_a_missing_file_says_so(tmp_path):
    with pytest.raises(AgentsFileError) as raised:
        agent_config(str(tmp_path / 'nowhere.yaml'))
    assert 'cannot read the file: No such file or directory' in str(raised.value)


@pytest.mark.parametrize('config', [
    AgentConfig(),
    AgentConfig(human=None),
    AgentConfig(human_suffix=''),
    AgentConfig(human='operator', human_suffix='_op', default='left_arm'),
    AgentConfig(default='left_arm', extra_agents=('right_arm',),
                assign={'h1': 'right_arm', 'ConnectLegPlate:h4_human': 'right_arm',
                        'TableAssembly:h2:ConnectLegPlate:h5_human': 'right_arm'}),
])
def test_agents_of_every_arc_at_once_are_each_arcs_agent(config):
    """What a planner is built with is `agent_of` every arc, whichever rule decides."""
    graph = load_graph(os.path.join(GRAPHS, 'TableAssembly.txt'))
    assert config.agents_of_arcs(graph) == tuple(config.agent_of(graph, a.id)
                                                 for a in graph.arcs)
