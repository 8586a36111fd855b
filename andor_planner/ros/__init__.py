"""The ROS 2 face: the interface contract (names, QoS), the planner node, the example
executor. These modules only translate between messages and core calls.
"""
