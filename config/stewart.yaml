# Stewart platform of Oen & Wang (2007), Table 1, in SI units (docs/method.md section 7).
# Mass data are the project's defaults (the paper's are in a thesis it cites).
type: stewart
name: stewart
# Base joints B_i (universal), fixed frame, m: 0.20 m circle at 85, 95, 205, 215, 325, 335 deg.
base_joints:
  - [0.017431, 0.199239, 0.000000]
  - [-0.017431, 0.199239, 0.000000]
  - [-0.181262, -0.084524, 0.000000]
  - [-0.163830, -0.114715, 0.000000]
  - [0.163830, -0.114715, 0.000000]
  - [0.181262, -0.084524, 0.000000]
# Platform joints r_i (spherical), platform frame UVW (origin at the mass centre P), m:
# 0.10 m circle at 35, 145, 155, 265, 275, 25 deg; limb i joins the i-th of each list.
platform_joints:
  - [0.081915, 0.057358, 0.000000]
  - [-0.081915, 0.057358, 0.000000]
  - [-0.090631, 0.042262, 0.000000]
  - [-0.008716, -0.099619, 0.000000]
  - [0.008716, -0.099619, 0.000000]
  - [0.090631, 0.042262, 0.000000]
platform:
  mass: 2.0                          # kg
  inertia: [0.005, 0.005, 0.010]     # kg m^2, principal moments about P in UVW
spindle:
  mass: 1.5                          # kg, the rotor
  offset: 0.05                       # m, rotor mass centre at P + offset w
  inertia: [2.1e-3, 2.1e-3, 6.75e-4] # kg m^2, about its centre in UVW (axial last)
  speed_rpm: 50000                   # rotor spin relative to the platform
tool:
  length: 0.10                       # m, l_t: P to the tool tip along w
  radius: 0.005                      # m, r_t
  k_r: 0.3                           # radial / tangential cutting-force ratio
link1:                               # cylinder
  mass: 0.5                          # kg
  offset: 0.05                       # m, rho1: from B_i along the leg
  inertia: [6.0e-4, 6.0e-4, 0.0]     # kg m^2 about its centre: transverse, transverse, axial
link2:                               # piston
  mass: 0.3
  offset: 0.05                       # m, rho2: from p_i back along the leg
  inertia: [3.6e-4, 3.6e-4, 0.0]
actuators:
  force_limit: 200.0                 # N
  speed_coefficient: 500.0           # N s/m (paper: 5 N per cm/s)
  stroke: [0.09, 0.40]               # m, leg length
joint_limits:
  base_max_angle: 1.3089969          # rad (75 deg) from the base normal +Z
  platform_max_angle: 1.3089969      # rad (75 deg) from the platform normal w
  min_link_distance: 0.012           # m between leg axes
singularity:
  max_condition: 100.0               # cond(J_p) bound
home:
  position: [0.0, 0.0, 0.15]         # m, platform centre P
  axis: [0.0, 0.0, 1.0]              # spindle axis w
