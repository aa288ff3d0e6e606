"""Planning requests (their lifecycle and outcomes), the worker thread that runs them and the
planner's own process. Imports `bomp_core`, `bomp_ros.params` / `bomp_ros.status` and `world/`."""
