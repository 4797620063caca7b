# Hexaglide (6-PUS) for the paper's example: the project's reconstruction
# (docs/method.md section 7).
# The paper's Table 2 lost its signs and rail directions. This layout keeps its magnitudes
# (rails at |Y| = 0.15 m and 0, platform joints on a 0.10 m circle, rods 0.60 m and 0.40 m,
# slider travel of the same size) with rails parallel to X in a base plane 0.324 m below the
# home platform centre, mirror-symmetric about the YZ plane (leg 1 <-> 2, 4 <-> 5, 3 <-> 6), and
# far from singular on the example contour (cond(J_p) <= 60 along phi = -theta). Picture:
# docs/hexaglide_layout.png. Mass data are the project's defaults.
type: hexaglide
name: hexaglide
# Rail points B0_i (slider position q_i = 0), fixed frame, m.
base_joints:
  - [0.000000, 0.150000, -0.174000]
  - [0.000000, 0.150000, -0.174000]
  - [0.000000, 0.000000, -0.174000]
  - [0.000000, -0.150000, -0.174000]
  - [0.000000, -0.150000, -0.174000]
  - [0.000000, 0.000000, -0.174000]
# Unit rail directions e_i: slider i sits at B0_i + q_i e_i.
rail_directions:
  - [1.000000, 0.000000, 0.000000]
  - [-1.000000, 0.000000, 0.000000]
  - [1.000000, 0.000000, 0.000000]
  - [1.000000, 0.000000, 0.000000]
  - [-1.000000, 0.000000, 0.000000]
  - [-1.000000, 0.000000, 0.000000]
rod_lengths: [0.6, 0.6, 0.4, 0.6, 0.6, 0.4]     # m
assembly_mode: [1, 1, 1, 1, 1, 1]               # +1: slider beyond the joint's foot along e_i
# Platform joints r_i, platform frame UVW, m: 0.10 m circle at 61, 119, -48, -74, 254, 228 deg.
platform_joints:
  - [0.048481, 0.087462, 0.000000]
  - [-0.048481, 0.087462, 0.000000]
  - [0.066913, -0.074314, -0.000000]
  - [0.027564, -0.096126, -0.000000]
  - [-0.027564, -0.096126, 0.000000]
  - [-0.066913, -0.074314, 0.000000]
platform:
  mass: 2.0
  inertia: [0.005, 0.005, 0.010]
spindle:
  mass: 1.5
  offset: 0.05
  inertia: [2.1e-3, 2.1e-3, 6.75e-4]
  speed_rpm: 50000
tool:
  length: 0.10
  radius: 0.005
  k_r: 0.3
link1:                     # slider (translates along its rail)
  mass: 1.0
  offset: 0.0
  inertia: [0.0, 0.0, 0.0]
link2:                     # rod, slender: mass centre at mid-length, m l^2 / 12 transverse
  mass: 0.5
  offset: [0.3, 0.3, 0.2, 0.3, 0.3, 0.2]
  inertia:
    - [0.015, 0.015, 0.0]
    - [0.015, 0.015, 0.0]
    - [0.0066666667, 0.0066666667, 0.0]
    - [0.015, 0.015, 0.0]
    - [0.015, 0.015, 0.0]
    - [0.0066666667, 0.0066666667, 0.0]
actuators:
  force_limit: 400.0            # N
  speed_coefficient: 1000.0     # N s/m (paper: 10 N per cm/s)
  stroke: [0.05, 0.80]          # m, slider travel
joint_limits:
  base_max_angle: 1.3089969     # rad (75 deg) about each joint's neutral axis
  platform_max_angle: 1.3089969
  min_link_distance: 0.012      # m between rod axes
  # Neutral axes: the rod directions at home (the joints are mounted along the rods).
  base_joint_axes:
    - [-0.835186, -0.104230, 0.540000]
    - [0.835186, -0.104230, 0.540000]
    - [-0.556223, -0.185786, 0.810000]
    - [-0.836862, 0.089790, 0.540000]
    - [0.836862, 0.089790, 0.540000]
    - [0.556223, -0.185786, 0.810000]
  platform_joint_axes:
    - [-0.835186, -0.104230, 0.540000]
    - [0.835186, -0.104230, 0.540000]
    - [-0.556223, -0.185786, 0.810000]
    - [-0.836862, 0.089790, 0.540000]
    - [0.836862, 0.089790, 0.540000]
    - [0.556223, -0.185786, 0.810000]
singularity:
  max_condition: 100.0
home:
  position: [0.0, 0.0, 0.15]
  axis: [0.0, 0.0, 1.0]
