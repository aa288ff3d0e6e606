# S3C2: the paper's scenario 3, case 2 (Table of transformation parameters).
# Obstacles are car-sized rectangles L x W = 4.689 x 1.942 m placed by (x, y, theta deg) of
# their blue-corner frame; the paper does not say how the rectangle lies in that frame:
#   O1 (-2.2, 0.4, 0.0) read as [0,W]x[0,L] in its own frame
#   O2 (2.3, 0.3, -5.0) read as [0,W]x[0,L] in its own frame
# S3: no horizontal reading leaves the 6 x 2.5 m spot free; upright cars leave a
# perpendicular spot x in [0, 2.5], y in [0, 6], entered with final heading pi/2.
# Paper start: (1.0, -2.0, 0.0 deg).
name: S3C2
vehicle: {model: bicycle, preset: paper_car}
limits: {v_max_mps: 2.0, steer_max_rad: 0.714, steer_rate_max_radps: 1.0}
start: {x: 1.0, y: -2.0, theta: 0.0}
goal: {x: 1.25, y: 1.5845, theta: 1.570796327, position_tolerance_m: 0.1, heading_tolerance_rad: 0.17}
obstacles:
- - [-2.2, 0.4]
  - [-0.258, 0.4]
  - [-0.258, 5.089]
  - [-2.2, 5.089]
- - [2.3, 0.3]
  - [4.23461, 0.130744]
  - [4.643283, 4.8019]
  - [2.708673, 4.971157]
safety_margin: 0.05
