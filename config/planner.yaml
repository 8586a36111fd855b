# Defaults of the andor_planner node, in ROS 2 params-file form:
#   ros2 run andor_planner planner_node --ros-args --params-file config/planner.yaml
# Copy this file and change what you need. Paths are relative to the working directory.
# A params file that is missing or not YAML stops the node with one line (exit code 2);
# a value of the wrong type, with every such problem listed (exit code 1).
# The table of these parameters, with their descriptors: andor_planner/ros/parameters.py.
andor_planner:
  ros__parameters:
    # Top-level AND/OR graph file; empty: the shipped two-leg table assembly.
    # Settable at run time: the reply comes at once (a file that cannot be a graph file is
    # refused there), the graph loads in the background while the node answers on the old
    # one, then the run starts over on it (revisions go on increasing) and ~/events says
    # graph_switched; a graph that does not load is graph_refused, with the problems, and
    # graph_file is put back.
    graph_file: ""
    # Read lower graphs from outside the top graph's folder tree too (false: refused unread).
    allow_lower_outside: false
    # YAML file assigning hyper-arcs to agents; empty: the human_suffix convention.
    agents_file: ""
    # Hyper-arcs whose name ends in this belong to human_agent; all others to robot_agent.
    human_suffix: "_human"
    human_agent: "human"
    robot_agent: "robot"
    # true: the parent of a solved hyper-arc is solved at once (no perception confirmation).
    auto_solve_parents: false
    # Leaves of a lower graph on activation: "auto" (solved at once) or "report" (the
    # reference's behaviour: the client reports them again).
    lower_leaves: "auto"
    # Failures of a hyper-arc (on ~/failed_hyperarcs) after which it is blocked (1 to 1000).
    failures_to_block: 1
    # Journal of accepted reports, replayed on start-up; empty: none.
    journal_file: ""
    # Publish the Graphviz DOT of the state on ~/graph_dot (built only while someone
    # subscribes to it).
    publish_dot: true
    # Least seconds between two publications of the latched state (bursts of reports cost
    # one publication; the latest state always goes out). 0: after every change.
    publish_period: 0.005
    # The same for ~/graph_dot, which is large and slow to build.
    # On big graphs it also goes out at most every ten times it takes to build.
    dot_period: 0.5
    # Graphs of more than 2000 nodes and hyper-arcs: least seconds between two plans that
    # ~/feasible takes progress and human_needed from (0: after every change, any size).
    progress_period: 1.0
    # Seconds between two /diagnostics messages (0.1 to 60).
    diagnostics_period: 1.0
