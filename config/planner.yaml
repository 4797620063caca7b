# Parameters of the lap_planner node: ros2 run lap_planner planner --ros-args --params-file
# config/planner.yaml (paths relative to the working directory, or absolute).
lap_planner:
  ros__parameters:
    robot_config: config/stewart.yaml
    contour: config/contours/paper_circle.yaml
    contour_reference: tool_tip
    problem: p2
    force: 0.0
    segments: 200
    tolerance: 1.0e-4
    max_iterations: 50
    method: default
    output_rate: 100.0
    bag_dir: bags
    record: true
    warm_up: true
