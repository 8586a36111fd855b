"""Start the AND/OR graph planner and, unless dashboard:=false, its web dashboard.

    ros2 launch andor_planner planner.launch.py
    ros2 launch andor_planner planner.launch.py graph_file:=/path/to/Task.txt \
        agents_file:=/path/to/agents.yaml journal_file:=/tmp/andor/journal.jsonl \
        dashboard_port:=8081
    ros2 launch andor_planner planner.launch.py dashboard:=false

Arguments (``ros2 launch andor_planner planner.launch.py --show-args`` lists them):
graph_file, agents_file, journal_file (empty: the node's defaults: the shipped example, the
``_human`` suffix convention, no journal), lower_leaves, dashboard (true/false),
dashboard_host, dashboard_port. The dashboard follows the planner started here
(``/andor_planner``, or ``<namespace>/andor_planner`` under a pushed namespace).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = 'andor_planner'

ARGUMENTS = (
    ('graph_file', '', 'Top-level AND/OR graph file; empty: the shipped table assembly.'),
    ('agents_file', '', 'YAML file assigning hyper-arcs to agents; empty: the _human suffix '
                        'convention.'),
    ('journal_file', '', 'Journal of accepted reports, replayed on start-up; empty: none.'),
    ('lower_leaves', 'auto', 'auto or report: how the leaves of a lower graph are solved.'),
    ('dashboard', 'true', 'Start the web dashboard too (true or false).'),
    ('dashboard_host', '127.0.0.1', 'Address the dashboard binds to (any but loopback needs '
                                    'its token, shown once on the terminal).'),
    ('dashboard_port', '8080', 'TCP port of the dashboard (0: any free port, logged).'),
)


def _text(name: str) -> ParameterValue:
    """A launch argument as a string parameter, also when it is empty or looks like a
    number (launch would otherwise read it as YAML)."""
    return ParameterValue(LaunchConfiguration(name), value_type=str)


def generate_launch_description() -> LaunchDescription:
    """The planner node, and the dashboard beside it when dashboard:=true."""
    planner = Node(
        package=PACKAGE, executable='planner_node', name='andor_planner', output='screen',
        parameters=[{'graph_file': _text('graph_file'), 'agents_file': _text('agents_file'),
                     'journal_file': _text('journal_file'),
                     'lower_leaves': _text('lower_leaves')}])
    dashboard = Node(
        package=PACKAGE, executable='dashboard', name='dashboard', output='screen',
        condition=IfCondition(LaunchConfiguration('dashboard')),
        # A relative name: the planner started here, in whatever namespace is pushed.
        parameters=[{'planner': 'andor_planner', 'host': _text('dashboard_host'),
                     'port': ParameterValue(LaunchConfiguration('dashboard_port'),
                                            value_type=int)}])
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description in ARGUMENTS),
        planner,
        dashboard,
    ])
