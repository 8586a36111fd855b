"""A file whose first line looks like a graph header (``creds 2 s3cr3t_ROOT``) but is not
a graph that loads: nothing of it in the parameter reply, the ``graph_refused`` event or
/rosout, at a run-time switch and at start-up."""
from __future__ import annotations

import json

from rcl_interfaces.msg import Log

from reliability_harness import add_to, LogRecorder
from test_graph_switch_node import events_of

SECRETS = ('s3cr3t_ROOT', 'AKIAIOSFODNN7EXAMPLE', 'hunter2', 'db_admin')
LOOK_LIKE_GRAPHS = {
    'creds': 'creds 2 s3cr3t_ROOT\nAWS_KEY AKIAIOSFODNN7EXAMPLE\npassword hunter2\n',
    'creds_header_only': 'creds 2 s3cr3t_ROOT\n',
    'creds_as_nodes': 'creds 2 s3cr3t_ROOT\nhunter2 0\ndb_admin 0\n',
}


def test_a_file_that_looks_like_a_graph_but_does_not_load_leaks_nothing(ros, tmp_path):
    logs = add_to(ros, LogRecorder(context=ros.context))
    ros.planner()
    probe = ros.probe()
    said = []
    for name, text in LOOK_LIKE_GRAPHS.items():
        path = tmp_path / name
        path.write_text(text)
        refused_before = len(events_of(probe, 'graph_refused'))
        changes = len(probe.parameter_changes)
        result = probe.set_planner_parameter('graph_file', str(path))
        said.append(result.reason)
        assert result.successful, result.reason
        probe.wait_for(lambda: len(events_of(probe, 'graph_refused')) > refused_before,
                       f'graph_refused for {name}')
        refusal = events_of(probe, 'graph_refused')[-1]
        # Where and what, in the format's words: enough to open the file and fix it.
        assert f'{path}:1:' in refusal['reason'], refusal
        said.append(json.dumps(refusal))
        probe.wait_parameter('graph_file', '', after=changes)      # put back
    logs.wait_for('not loaded, keeping', Log.ERROR)
    said += [record.msg for record in logs.records]
    for secret in SECRETS:
        assert not any(secret in text for text in said), (secret, said)
