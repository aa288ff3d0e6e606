# S4C1: the paper's scenario 4, case 1 (Table of transformation parameters).
# Obstacles are car-sized rectangles L x W = 4.689 x 1.942 m placed by (x, y, theta deg) of
# their blue-corner frame; the paper does not say how the rectangle lies in that frame:
#   O1 (-6.3, 0.3, 20.0) read as [0,L]x[-W,0] in its own frame
#   O2 (6.8, -1.0, 40.0) read as [0,L]x[-W,0] in its own frame
#   O3 (2.0, 3.6, 60.0) read as [0,L]x[-W,0] in its own frame
#   O4 (-1.5, -2.2, -3.0) read as [0,L]x[-W,0] in its own frame
# Paper start: (-5.0, 7.5, 0.0 deg).
name: S4C1
vehicle: {model: bicycle, preset: paper_car}
limits: {v_max_mps: 2.0, steer_max_rad: 0.714, steer_rate_max_radps: 1.0}
start: {x: -5.0, y: 7.5, theta: 0.0}
goal: {x: 1.5845, y: 1.25, theta: 0.0, position_tolerance_m: 0.1, heading_tolerance_rad: 0.17}
obstacles:
- - [-5.635797, -1.524883]
  - [-1.229578, 0.078849]
  - [-1.893781, 1.903732]
  - [-6.3, 0.3]
- - [8.048294, -2.487658]
  - [11.640276, 0.526373]
  - [10.391982, 2.014031]
  - [6.8, -1.0]
- - [3.681821, 2.629]
  - [6.026321, 6.689793]
  - [4.3445, 7.660793]
  - [2.0, 3.6]
- - [-1.601636, -4.139339]
  - [3.080937, -4.384742]
  - [3.182574, -2.445403]
  - [-1.5, -2.2]
safety_margin: 0.05
