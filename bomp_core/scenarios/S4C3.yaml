# S4C3: the paper's scenario 4, case 3 (Table of transformation parameters).
# Obstacles are car-sized rectangles L x W = 4.689 x 1.942 m placed by (x, y, theta deg) of
# their blue-corner frame; the paper does not say how the rectangle lies in that frame:
#   O1 (-6.3, 0.3, 20.0) read as [0,L]x[-W,0] in its own frame
#   O2 (6.8, -1.0, 40.0) read as [0,L]x[-W,0] in its own frame
#   O3 (2.0, 3.6, 60.0) read as [0,L]x[-W,0] in its own frame
#   O4 (-1.5, -2.2, -3.0) read as [0,L]x[-W,0] in its own frame
# Paper start: (-1.0, 6.0, 0.0 deg).
# That start overlaps an obstacle (or clears it by MJ < 0.06); moved by 0.110 m to (-1.095, 6.055).
name: S4C3
vehicle: {model: bicycle, preset: paper_car}
limits: {v_max_mps: 2.0, steer_max_rad: 0.714, steer_rate_max_radps: 1.0}
start: {x: -1.095, y: 6.055, theta: 0.0}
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
