"""Part programs: CAM cutter-location files and 5-axis G-code, their placement on the
machine, and the time law that turns them into a contour the planner can execute.

The seam between the readers and the time law is :class:`~.toolpath.Toolpath`.
"""
from .toolpath import Toolpath  # noqa: F401
