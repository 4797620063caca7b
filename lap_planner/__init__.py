"""lap_planner: optimal dynamic trajectory planning of the redundant spindle rotation of a
linearly actuated platform machine tool (Oen & Wang 2007), with a ROS 2 node around it."""
__version__ = '0.1.0'
