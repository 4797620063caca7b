"""The ROS 2 wing: the planning node, message conversions, MCAP recording and replay.

Everything that imports rclpy or ROS message packages lives here; the core
(``lap_planner`` outside this package) imports without ROS.
"""
