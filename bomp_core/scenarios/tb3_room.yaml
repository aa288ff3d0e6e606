# The sample SLAM-style map (bomp_core/maps/room.yaml, drawn by scripts/make_sample_map.py): a
# 4 m x 4 m room at 5 cm with a table, an L-shaped sofa, a wardrobe, a shelf and a plant. The map's
# occupied cells become convex obstacles (bomp_core.geometry.gridmap); the burger crosses the room.
name: tb3_room
vehicle: {model: unicycle, preset: burger}
limits: {v_max_mps: 0.22, omega_max_radps: 2.84}
start: {x: 0.5, y: 0.5, theta: 0.0}
goal: {x: 2.6, y: 2.0, theta: 1.5707963268, position_tolerance_m: 0.03, heading_tolerance_rad: 0.1}
map: ../maps/room.yaml
map_conversion: {occupied_threshold: 65, include_unknown: true, simplify_m: 0.03, inflation_m: 0.0}
obstacles: []
safety_margin: 0.1
