"""andor_planner: hierarchical AND/OR graph task planning for human-robot collaboration.

The planning core (graph files, hierarchy, planner state and costs, agents, DOT, JSON
documents, journal) never imports rclpy; `planner_node` is the ROS 2 face over it and `andor`
the command line face.
"""

__version__ = '0.1.0'
