# S1C3: the paper's scenario 1, case 3 (Table of transformation parameters).
# Obstacles are car-sized rectangles L x W = 4.689 x 1.942 m placed by (x, y, theta deg) of
# their blue-corner frame; the paper does not say how the rectangle lies in that frame:
#   O1 (-5.6, 0.6, -10.0) read as [0,L]x[0,W] in its own frame
#   O2 (5.8, -0.5, 13.0) read as [0,L]x[-W,0] in its own frame
# Paper start: (0.0, -2.75, 180.0 deg).
name: S1C3
vehicle: {model: bicycle, preset: paper_car}
limits: {v_max_mps: 2.0, steer_max_rad: 0.714, steer_rate_max_radps: 1.0}
start: {x: 0.0, y: -2.75, theta: 3.141592654}
goal: {x: 1.5845, y: 1.25, theta: 0.0, position_tolerance_m: 0.1, heading_tolerance_rad: 0.17}
obstacles:
- - [-5.6, 0.6]
  - [-0.982236, -0.214236]
  - [-0.645012, 1.69826]
  - [-5.262775, 2.512497]
- - [6.236855, -2.392227]
  - [10.805676, -1.337431]
  - [10.368821, 0.554795]
  - [5.8, -0.5]
safety_margin: 0.05
