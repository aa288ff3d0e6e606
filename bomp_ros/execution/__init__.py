"""Driving one plan open loop: the follower (the plan's clock, tracking), its commands on the
wheels' spin-up model, and what a handover in motion starts from. Imports `bomp_core`,
`bomp_ros.params` / `bomp_ros.status`, `world/` and `planning/`."""
