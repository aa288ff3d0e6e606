# S2C2: the paper's scenario 2, case 2 (Table of transformation parameters).
# Obstacles are car-sized rectangles L x W = 4.689 x 1.942 m placed by (x, y, theta deg) of
# their blue-corner frame; the paper does not say how the rectangle lies in that frame:
#   O1 (-7.0, 2.8, -55.0) read as [0,L]x[0,W] in its own frame
#   O2 (5.8, -0.5, 13.0) read as [0,L]x[-W,0] in its own frame
# Paper start: (-8.0, 0.0, -30.0 deg).
# That start overlaps an obstacle (or clears it by MJ < 0.06); moved by 0.090 m to (-8.052, -0.074).
name: S2C2
vehicle: {model: bicycle, preset: paper_car}
limits: {v_max_mps: 2.0, steer_max_rad: 0.714, steer_rate_max_radps: 1.0}
start: {x: -8.052, y: -0.074, theta: -0.523598776}
goal: {x: 1.5845, y: 1.25, theta: 0.0, position_tolerance_m: 0.1, heading_tolerance_rad: 0.17}
obstacles:
- - [-7.0, 2.8]
  - [-4.3105, -1.041004]
  - [-2.719707, 0.072882]
  - [-5.409207, 3.913885]
- - [6.236855, -2.392227]
  - [10.805676, -1.337431]
  - [10.368821, 0.554795]
  - [5.8, -0.5]
safety_margin: 0.05
