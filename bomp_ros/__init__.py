"""The planner node and what it is made of, grouped by role, in layers that import only downwards
(`tests/test_layers.py` enforces it):

    ros/         the node and its ROS adapters (messages, parameters, markers, the executable)
    decisions/   the phases and transitions, and the supervisor that makes them
    execution/   driving one plan open loop: the follower, its commands, the wheels' spin-up, handovers
    planning/    planning requests, the worker thread and the planner's own process
    world/       what the robot knows of the world: odometry, obstacles, maps, the plan check
    perception/  (reserved) sensors to obstacles: may import bomp_core, params/status, world/ and
                 ros/'s conversions and markers, nothing above

`params.py` (the parameter table, ROS-free) and `status.py` (states, severities, status text) are
shared by all of them and import only `bomp_core`.
"""
