# Job: the small 5-axis G-code program (table-rotary-tilting XYZAC, tool-centre-point).
program: ../programs/tilt_5axis.ngc
format: gcode
kinematics: xyzac-trt
robot: ../stewart.yaml
placement: auto
time_law:
  path_tolerance: 5.0e-5
  rapid_feed: 0.05
planning:
  problem: p2
