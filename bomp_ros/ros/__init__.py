"""The node and its ROS adapters: `planner_node` (publishers, subscriptions, timers), the
executable (`planner_main`), message conversions and markers. The top layer: it may import every
other part of `bomp_ros`. `conversions` and `markers` import only `bomp_ros.params` and
`bomp_core` (so that `perception/` may use them)."""
