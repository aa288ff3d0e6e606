# Reconstruction of the paper's TurtleBot3 experiment (section "Physical Experiment"): seven convex
# obstacles in a 1.5 m x 1.5 m area; the robot must stop at the centre of a 0.5 m x 0.5 m white
# square, here [0.5, 1.0] x [0.5, 1.0] with its centre at (0.75, 0.75). The paper shows a photo
# only, so the obstacle shapes and places are ours: boxes, a triangle and two irregular polygons
# that leave the square reachable only by threading between them.
name: tb3_experiment
vehicle: {model: unicycle, preset: burger}
limits: {v_max_mps: 0.22, omega_max_radps: 2.84}
start: {x: 0.15, y: 0.15, theta: 0.0}
goal: {x: 0.75, y: 0.75, theta: 1.5707963268, position_tolerance_m: 0.02, heading_tolerance_rad: 0.1}
obstacles:
  - [[0.30, 0.00], [0.45, 0.00], [0.45, 0.35], [0.30, 0.35]]
  - [[0.00, 0.65], [0.25, 0.65], [0.25, 0.80], [0.00, 0.80]]
  - [[0.52, 0.30], [0.78, 0.24], [0.66, 0.47]]
  - [[1.05, 0.55], [1.20, 0.55], [1.20, 0.95], [1.05, 0.95]]
  - [[0.20, 1.00], [0.40, 0.95], [0.45, 1.15], [0.25, 1.20]]
  - [[0.60, 1.10], [0.90, 1.10], [0.90, 1.22], [0.60, 1.22]]
  - [[1.15, 0.15], [1.35, 0.10], [1.45, 0.25], [1.35, 0.40], [1.18, 0.35]]
safety_margin: 0.15  # MJ margin; about 1.5 cm of clearance for the burger's footprint
