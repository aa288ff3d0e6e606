"""The node's decisions: its phases and transition table (`transitions`), the supervisor that
makes them (`supervisor`, `replanning`, and `contacts`: what the driven plan meets) and what each call asks the node to do (`effects`).
ROS-free. Imports everything below it (`execution/`, `planning/`, `world/`, `bomp_ros.params` /
`bomp_ros.status`, `bomp_core`), never `ros/`."""
