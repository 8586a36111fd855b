"""The ROS 2 face: the interface contract (names, QoS), the planner node and the modules it
wires together (parameters, wire format, coalescer, diagnostics, process start and end), the
example executor. These modules only translate between messages and core calls.
"""
