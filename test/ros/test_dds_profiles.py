"""The node process's Fast DDS profiles: taken unless the user has profiles of their own."""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET

from andor_planner.ros.dds_profiles import NODE_PROFILES, PROFILES_VARIABLE, use_node_profiles
from andor_planner.ros.interface import HEARTBEAT_PERIOD, REPORT_QUEUE_DEPTH
from andor_planner.ros.share import find_share_directory

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def shipped_config() -> str:
    return os.path.join(find_share_directory().path, 'config')


def test_the_node_takes_its_profiles_when_none_are_set(monkeypatch):
    monkeypatch.setenv(PROFILES_VARIABLE, '')      # unset; restored after the test
    assert use_node_profiles(shipped_config()) is None
    path = os.environ[PROFILES_VARIABLE]
    assert path == os.path.join(shipped_config(), NODE_PROFILES)
    root = ET.parse(path).getroot()
    period = root.find('p:data_writer/p:times/p:heartbeatPeriod', NS)
    assert (period.find('p:sec', NS).text, period.find('p:nanosec', NS).text) == \
        ('0', str(round(HEARTBEAT_PERIOD * 1e9)))
    limits = root.find('p:data_reader/p:topic/p:resourceLimitsQos', NS)
    # The readers hold what the report queue holds: one home, ros/interface.py.
    assert limits.find('p:max_samples', NS).text == str(REPORT_QUEUE_DEPTH)
    assert limits.find('p:max_samples_per_instance', NS).text == str(REPORT_QUEUE_DEPTH)
    # Already ours (a node started by another): nothing to say.
    assert use_node_profiles(shipped_config()) is None


def test_profiles_of_the_user_are_kept(monkeypatch, tmp_path):
    mine = tmp_path / 'mine.xml'
    monkeypatch.setenv(PROFILES_VARIABLE, str(mine))
    said = use_node_profiles(shipped_config())
    assert os.environ[PROFILES_VARIABLE] == str(mine)
    assert said and 'used as they are' in said


def test_without_the_file_fast_dds_defaults_stay(monkeypatch, tmp_path):
    monkeypatch.setenv(PROFILES_VARIABLE, '')
    said = use_node_profiles(str(tmp_path))
    assert os.environ[PROFILES_VARIABLE] == ''
    assert said and 'not found' in said
