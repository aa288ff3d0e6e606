"""What the robot knows of the world: odometry, the obstacle store, maps, and the plan check
against the obstacles in force. Imports `bomp_core` and `bomp_ros.params` / `bomp_ros.status` only."""
