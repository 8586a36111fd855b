"""The one agent-override rule of the node and the command line: the agents file, with every
value given explicitly overriding it and None deferring to it."""
from __future__ import annotations

import pytest

from andor_planner.core.agents import agent_config, AgentConfig, AgentsFileError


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
