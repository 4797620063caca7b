# Job: the small 3-axis G-code slot on the Stewart platform.
program: ../programs/slot_3axis.ngc
format: gcode
kinematics: xyz
robot: ../stewart.yaml
placement: auto                   # centre the program around the home tool tip, turned over
time_law:
  path_tolerance: 5.0e-5
  rapid_feed: 0.05
planning:
  problem: p2
