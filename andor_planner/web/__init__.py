"""The dashboard's web face: an aiohttp server, the picture of the task, the static pages.

Nothing here imports rclpy: the ROS side (andor_planner/ros/dashboard.py) hands the server a
`PlannerLink` that holds the planner's latest documents and sends reports, and tells the
server when something changed.
"""
