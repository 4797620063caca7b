# Job: the small APT pocket on the Stewart platform. The placement turns the workpiece over
# (the robot's tool points up, the CAM's tool axis +Z points down onto the part) and puts
# the program's bounding box around the home tool tip (as `lap-planner place` prints it).
program: ../programs/pocket.apt
format: apt
robot: ../stewart.yaml
chord_tolerance: 5.0e-6          # m
placement:
  translation: [0.0, 0.0, 0.2545]   # m
  rotation: {rpy_deg: [180, 0, 0]}
time_law:                         # handed to the time law, which validates its keys
  path_tolerance: 5.0e-5          # m, corner blending (like G64 P)
  rapid_feed: 0.05                # m/s
planning:
  problem: p2
  segments: 400
