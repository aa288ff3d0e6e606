"""Obstacles from a 2-D lidar (`ros2 run bomp_ros scan_obstacles`): scans in, tracked convex polygons out.

The pipeline, one pure module a step (no ROS, testable without DDS):
  beams       LaserScan ranges -> points in the odometry frame at each beam's time, the odometry pose
              interpolated there and the sensor's mount on the robot applied
  map_filter  points on the known map's occupied cells dropped
  clustering  the rest grouped by the gap between neighbouring beams (obstacle_detector's rule)
  cover       each group -> a convex polygon that covers the object, not only its lit side
  cv_filter   a constant-velocity Kalman filter with outlier gating (reusable: any stamped positions)
  tracker     groups matched to tracks (Hungarian assignment), stable ids, deletion after misses
  pipeline    the steps above as one call per scan, and its parameters
The node (`node`) and its message conversions and markers (`messages`) are the only ROS parts.
"""
