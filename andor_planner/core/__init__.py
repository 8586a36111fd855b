"""The planning core: graph files, the loaded hierarchy, the planner state and its costs,
agents, the journal and the documents it all turns into. Nothing here imports rclpy (a test
checks it), so the core runs and is tested without ROS.
"""
