"""The planner node's interface contract: its name, topic and service names, QoS profiles.

The node, the example executor, the dashboard, the live command line and the tests all take
names and profiles from here, so a topic is renamed or a profile changed in one place.
Topic names are relative to the planner node (``~/`` in the node, ``<planner>/`` in a
client); `planner_topic` builds the absolute name a client uses.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: The planner node's default name (its private namespace is ``/andor_planner``).
NODE_NAME = 'andor_planner'
DEFAULT_PLANNER = '/' + NODE_NAME

# Reports in (std_msgs/String: a name, {"name", "graph", "agent"} or a list).
SOLVED_NODES = 'solved_nodes'
SOLVED_HYPERARCS = 'solved_hyperarcs'
#: A hyper-arc an agent tried and could not do (same payloads, plus an optional "reason").
FAILED_HYPERARCS = 'failed_hyperarcs'
#: An agent leaves or comes back: {"agent": .., "available": true|false, "reason": ..}.
AGENT_AVAILABILITY = 'agent_availability'
# Latched state out (std_msgs/String).
FEASIBLE = 'feasible'
ASSIGNMENTS = 'assignments'
#: What changed in ~/feasible since the document before (andor_planner/feasible_delta/1).
FEASIBLE_DELTA = 'feasible_delta'
GRAPH_DOT = 'graph_dot'
#: The task's structure, once per loaded graph (andor_planner/graph/1, core/graph_document.py),
#: and the state of each of its items (andor_planner/graph_state/1, only for a subscriber):
#: what a picture is drawn from, where ~/graph_dot is DOT text for DOT tools.
GRAPH = 'graph'
GRAPH_STATE = 'graph_state'
NEXT_ACTION = 'next_action'          # per agent: <agent>/next_action
# Answers out (std_msgs/String JSON, one per report item, undo and reset).
EVENTS = 'events'
DIAGNOSTICS = '/diagnostics'
# Services (std_srvs/Trigger, JSON in `message`).
GET_PLAN = 'get_plan'
UNDO = 'undo'
RESET = 'reset'

#: The report topics and the report kind each carries (the kinds `Session.submit` takes).
REPORT_TOPICS = {SOLVED_NODES: 'node', SOLVED_HYPERARCS: 'hyperarc',
                 FAILED_HYPERARCS: 'failed', AGENT_AVAILABILITY: 'availability'}

#: Keep-last depth of the report inputs: ten seconds of reports at 1000/s fit, so a burst
#: while the node is busy (a graph switch, a slow journal disk) loses nothing.
REPORT_QUEUE_DEPTH = 10000
#: The events answer the reports one for one, so they get the same depth: a reliable
#: keep-last writer drops its oldest sample when full, acknowledged or not, and a client
#: counting its answers through a burst would miss some.
EVENTS_QUEUE_DEPTH = REPORT_QUEUE_DEPTH

#: Deltas follow each other: a client applies them in order from the latched ~/feasible,
#: so the queue holds a few seconds of changes at the node's fastest (one per 5 ms); a
#: client that falls further behind sees a gap in the revisions and reads ~/feasible again.
DELTA_QUEUE_DEPTH = 1000
#: Answers the node may have sent that some subscriber has not acknowledged: before it
#: sends more, it waits for them (see answers.py). Below the events' depth, so the writer
#: never has to drop an answer a subscriber has not got (the tenth left is a margin).
ANSWER_WINDOW = EVENTS_QUEUE_DEPTH * 9 // 10
#: Seconds the node waits for a subscriber of ~/events that has not acknowledged its
#: answers before it goes on without it (longer than Fast DDS's default heartbeat period,
#: 3 s, in case the node's own profiles, config/fastdds_node.xml, are not in use).
ANSWER_PATIENCE = 10.0

#: Seconds between a reliable writer's requests for acknowledgements in the node's process
#: (config/fastdds_node.xml's heartbeatPeriod; Fast DDS's default is 3 s). A wait of the
#: answers' flow control lasts about one period when the subscribers kept up, so this is
#: what a full window costs a report's latency.
HEARTBEAT_PERIOD = 0.01

#: Reliable, keep-last 1, transient_local: a subscriber that joins late gets the last state.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Reports: reliable and deep, so a burst is queued rather than dropped.
REPORT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REPORT_QUEUE_DEPTH,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: The node's own report subscriptions: keep-all, so that reports the node has not taken
#: yet are never dropped on its side (a keep-last reader drops its oldest when full;
#: a keep-all one stops acknowledging, and the reporter's writer holds them).
REPORT_SUBSCRIPTION_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                     reliability=ReliabilityPolicy.RELIABLE,
                                     durability=DurabilityPolicy.VOLATILE)
#: Events: reliable, volatile (an answer is for who was listening when it was given).
EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=EVENTS_QUEUE_DEPTH,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: ~/feasible_delta: reliable, volatile (a delta is of use only after the document before).
DELTA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DELTA_QUEUE_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS_QOS = 10


def next_action_topic(agent: str) -> str:
    """The relative topic on which `agent`'s next action is latched."""
    return f'{agent}/{NEXT_ACTION}'


def planner_topic(planner: str, topic: str) -> str:
    """The absolute name of one of the planner's topics or services, as a client uses it:
    ``planner_topic('/andor_planner', FEASIBLE)`` is ``/andor_planner/feasible``."""
    if topic.startswith('/'):
        return topic
    planner = planner.rstrip('/') or ''
    if planner and not planner.startswith('/'):
        planner = '/' + planner
    return f'{planner}/{topic}'


def private(topic: str) -> str:
    """The node-relative form (``~/feasible``) of a topic or service name."""
    return topic if topic.startswith('/') else f'~/{topic}'


# The endpoint table: what docs/ros_interface.md lists, checked against it by
# test/package/test_docs.py (which reads this module with ast, without starting ROS). Plain
# data: the node does not build its endpoints from it; it names what the constants above
# mean to a client. Names are relative to the planner node; QoS is the name of the profile
# above ('services_default': rclpy's default profile for services).

#: (name, direction, message type, QoS name, meaning), one per endpoint of the node.
ENDPOINTS = (
    (SOLVED_NODES, 'in', 'std_msgs/msg/String', 'REPORT_SUBSCRIPTION_QOS',
     'report: nodes perception confirms'),
    (SOLVED_HYPERARCS, 'in', 'std_msgs/msg/String', 'REPORT_SUBSCRIPTION_QOS',
     'report: hyper-arcs an agent completed'),
    (FAILED_HYPERARCS, 'in', 'std_msgs/msg/String', 'REPORT_SUBSCRIPTION_QOS',
     'report: hyper-arcs an agent tried and could not do'),
    (AGENT_AVAILABILITY, 'in', 'std_msgs/msg/String', 'REPORT_SUBSCRIPTION_QOS',
     'an agent leaves or comes back'),
    (FEASIBLE, 'out', 'std_msgs/msg/String', 'LATCHED_QOS',
     'what can be done now, with costs and agents, and the run\'s status'),
    (FEASIBLE_DELTA, 'out', 'std_msgs/msg/String', 'DELTA_QOS',
     'what changed in ~/feasible since the document before'),
    (ASSIGNMENTS, 'out', 'std_msgs/msg/String', 'LATCHED_QOS',
     'which agent does which feasible hyper-arc now'),
    ('<agent>/' + NEXT_ACTION, 'out', 'std_msgs/msg/String', 'LATCHED_QOS',
     'scope:arc the agent should do now, or empty'),
    (GRAPH, 'out', 'std_msgs/msg/String', 'LATCHED_QOS',
     'the task\'s structure: instances, nodes, arcs, once per loaded graph'),
    (GRAPH_STATE, 'out', 'std_msgs/msg/String', 'LATCHED_QOS',
     'the state of every item of ~/graph, built only while someone subscribes'),
    (GRAPH_DOT, 'out', 'std_msgs/msg/String', 'LATCHED_QOS',
     'Graphviz DOT of the state, built only while someone subscribes'),
    (EVENTS, 'out', 'std_msgs/msg/String', 'EVENTS_QOS',
     'one answer per report item, undo and reset, and the node\'s own news'),
    (DIAGNOSTICS, 'out', 'diagnostic_msgs/msg/DiagnosticArray', 'DIAGNOSTICS_QOS',
     'the planner\'s health, every diagnostics_period'),
    (GET_PLAN, 'service', 'std_srvs/srv/Trigger', 'services_default',
     'the least-cost remaining plan, JSON in message'),
    (UNDO, 'service', 'std_srvs/srv/Trigger', 'services_default',
     'take back the last accepted report'),
    (RESET, 'service', 'std_srvs/srv/Trigger', 'services_default',
     'back to the initial state'),
)

#: The `action` of an event on ~/events: the report kinds (REPORT_TOPICS' values), undo and
#: reset, and the node's own events (a run-time graph switch done or refused, a journal
#: that failed).
EVENT_ACTIONS = ('node', 'hyperarc', 'failed', 'availability', 'undo', 'reset',
                 'graph_switched', 'graph_refused', 'journal')
