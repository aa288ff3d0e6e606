# bomp_planner for a TurtleBot3 waffle_pi (ROS 2 Jazzy). Use with
#   ros2 run bomp_ros planner --ros-args --params-file $(ros2 pkg prefix bomp_ros)/share/bomp_ros/config/waffle_pi.yaml
# "/**/bomp_planner" matches the node in any namespace. Every parameter is listed with its
# value; `ros2 param describe /bomp_planner <name>` prints its range and meaning.
/**/bomp_planner:
  ros__parameters:
    frame_id: odom                    # REP 105: plan in odom; goals, odometry, obstacles stamped in it
    base_frame_id: base_footprint     # TurtleBot3's odometry child frame
    robot_model: waffle_pi
    footprint: ""                     # "" keeps the preset's (ROBOTIS URDF bounding box)
    v_max_mps: 0.26                   # TurtleBot3 waffle_pi limits (turtlebot3_teleop)
    omega_max_radps: 1.82
    control_rate_hz: 20.0
    cmd_vel_stamped: true             # Jazzy turtlebot3_node takes TwistStamped
    goal_position_tolerance_m: 0.05
    goal_heading_tolerance_rad: 0.1
    replan_position_tolerance_m: 0.02  # docs/sim.md, drift tolerances: within the clearance of safety_margin 0.2
    replan_heading_tolerance_rad: 0.05
    replan_time_tolerance_s: 0.1      # commands arrive late by up to about two control periods
    max_replans: 3
    odom_timeout_s: 0.5               # turtlebot3_node publishes odom at 30 Hz (sim: 50 Hz)
    obstacle_timeout_s: 0.0           # keep obstacles until removed (the sim republishes at 1 Hz)
    obstacle_velocity_window_s: 1.5   # velocities from the polygons stamped within the last 1.5 s
    obstacle_max_speed_mps: 3.0       # faster is a jump (a new object under an old id), not a motion
    obstacle_prediction_horizon_s: 5.0
    obstacle_deviation_tolerance_m: 0.1
    obstacles_transient_local: false
    safety_margin: 0.2                # MJ margin: about 4 cm of clearance for the waffle_pi (docs/sim.md, drift tolerances)
    beta: 0.5
    max_goal_distance_m: 10.0
    status_rate_hz: 2.0
    stop_publish_s: 1.0
    planning_timeout_s: 10.0          # planner budget per call; partial plans are executed; 0 = none
    quick_start: true                 # from rest, drive the search's validated path at once; its optimum takes over in motion
    prebuild_nlps: true               # build the NLPs at start (seconds, on the planning thread): goals are planned warm
    nlp_cache_dir: ""                 # built NLPs on disk: "" = $BOMP_NLP_CACHE_DIR or ~/.cache/bomp/nlp; "none" = off
    planner_config: ""                # planner settings, as a scenario's planner: section, e.g. "{stage2: {slots: 3}}"
    plan_library: ""                  # solved plans that start new ones (SQLite file); "" = off, "default" = ~/.cache/bomp/plans.sqlite
    map_occupied_threshold: 65        # map cells >= this are obstacles (map_server's occupied_thresh 0.65)
    map_include_unknown: false        # true: unexplored (-1) cells are obstacles too
    map_simplify_m: 0.03              # outline simplification, grown back so every occupied cell stays covered
    map_inflation_m: 0.0              # extra margin around map obstacles (the MJ safety_margin already applies)
    localization_pose_topic: ""       # e.g. amcl_pose (with frame_id map): odometry in odom_frame_id, map -> odom from both
    odom_frame_id: odom               # odometry's frame when localization_pose_topic is set
