"""What the robot knows of the world: odometry, the obstacle store, maps, the plan check
against the obstacles in force, and the constant-velocity filter that tracks what moves. Imports `bomp_core` and `bomp_ros.params` / `bomp_ros.status` only."""
