"""The planner on a real TurtleBot3: its bringup, scan_obstacles on its lidar, and the planner; with
a map, map_server and AMCL too, the planner then planning in `map` on AMCL's pose.

    export TURTLEBOT3_MODEL=burger LDS_MODEL=LDS-01       # as turtlebot3_bringup reads them
    ros2 launch bomp_ros robot.launch.py                  # no map: obstacles from the lidar, plans in odom
    ros2 launch bomp_ros robot.launch.py map:=$HOME/map.yaml initial_x:=0.0 initial_y:=0.0 initial_yaw:=0.0
    ros2 launch bomp_ros robot.launch.py bringup:=false   # on a PC, the bringup running on the robot

Frames (REP 105): turtlebot3_node publishes `odom` (odom -> base_footprint), robot_state_publisher
base_footprint -> base_link -> base_scan. scan_obstacles needs no tf: it reads `odom` and puts the
scanner at its mount (burger -0.032 m, waffle_pi -0.064 m behind base_footprint) and publishes its
polygons in `odom`. Without a map the planner plans in `odom`. With one, AMCL publishes `amcl_pose`
in `map` (and map -> odom on tf, for rviz2); the planner plans in `map`, composes map -> odom from
amcl_pose and odometry at the same stamp (localization_pose_topic), and takes the goals in `map`,
scan_obstacles' polygons in `odom` and map_server's `map` in `map`. docs/real_robot.md has the rest.
The `launch` package is not installable in this repo's .venv; tests/test_launch_robot.py checks
this file without importing it.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "bomp_ros"
BRINGUP_PACKAGE = "turtlebot3_bringup"
BRINGUP_LAUNCH = "robot.launch.py"
# Planner parameter files per robot model, in share/bomp_ros/config.
PARAM_FILES = {"burger": "burger.yaml", "waffle_pi": "waffle_pi.yaml"}
# base_scan's x on base_footprint (turtlebot3_description's URDFs).
SENSOR_X_M = {"burger": -0.032, "waffle_pi": -0.064}
# Readings beyond the lidar's range are ignored (LDS-01: 0.12-3.5 m, LDS-02: 0.16-8 m).
MAX_RANGE_M = {"LDS-01": 3.5, "LDS-02": 8.0}
LOCALIZATION_POSE_TOPIC = "amcl_pose"


def _flag(context, name):
    return LaunchConfiguration(name).perform(context).lower() in ("true", "1")


def _bringup(context):
    if not _flag(context, "bringup"):
        return []
    launch_dir = os.path.join(get_package_share_directory(BRINGUP_PACKAGE), "launch")
    return [IncludeLaunchDescription(PythonLaunchDescriptionSource(os.path.join(launch_dir, BRINGUP_LAUNCH)))]


def _localization(context, map_yaml):
    """map_server + AMCL under a lifecycle manager that configures and activates both."""
    initial_pose = {"x": float(LaunchConfiguration("initial_x").perform(context)),
                    "y": float(LaunchConfiguration("initial_y").perform(context)), "z": 0.0,
                    "yaw": float(LaunchConfiguration("initial_yaw").perform(context))}
    map_server = Node(package="nav2_map_server", executable="map_server", name="map_server", output="screen",
                      parameters=[{"yaml_filename": map_yaml, "frame_id": "map"}])
    amcl = Node(package="nav2_amcl", executable="amcl", name="amcl", output="screen",
                parameters=[{"base_frame_id": "base_footprint", "odom_frame_id": "odom", "global_frame_id": "map",
                             "scan_topic": "scan", "robot_model_type": "nav2_amcl::DifferentialMotionModel",
                             "set_initial_pose": True, "initial_pose": initial_pose}])
    manager = Node(package="nav2_lifecycle_manager", executable="lifecycle_manager", name="lifecycle_manager_localization",
                   output="screen", parameters=[{"autostart": True, "node_names": ["map_server", "amcl"]}])
    return [map_server, amcl, manager]


def _nodes(context):
    model = LaunchConfiguration("robot_model").perform(context)
    lds = LaunchConfiguration("lds_model").perform(context)
    map_yaml = LaunchConfiguration("map").perform(context)
    params = os.path.join(get_package_share_directory(PACKAGE), "config", PARAM_FILES[model])
    scan_obstacles = Node(
        package=PACKAGE, executable="scan_obstacles", name="scan_obstacles", output="screen",
        parameters=[{"robot_model": model, "sensor_x_m": SENSOR_X_M[model], "max_range_m": MAX_RANGE_M[lds],
                     "frame_id": "odom"}
                    | ({"localization_pose_topic": LOCALIZATION_POSE_TOPIC, "map_frame_id": "map"} if map_yaml else {})],
    )
    in_map = {"frame_id": "map", "odom_frame_id": "odom", "localization_pose_topic": LOCALIZATION_POSE_TOPIC}
    planner = Node(package=PACKAGE, executable="planner", name="bomp_planner", output="screen",
                   parameters=[params, in_map if map_yaml else {"frame_id": "odom"}])
    return _bringup(context) + (_localization(context, map_yaml) if map_yaml else []) + [scan_obstacles, planner]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("robot_model", default_value=os.environ.get("TURTLEBOT3_MODEL", "burger"),
                              choices=sorted(PARAM_FILES), description="TurtleBot3 model (TURTLEBOT3_MODEL)"),
        DeclareLaunchArgument("lds_model", default_value=os.environ.get("LDS_MODEL", "LDS-01"),
                              choices=sorted(MAX_RANGE_M), description="The lidar (LDS_MODEL)"),
        DeclareLaunchArgument("map", default_value="",
                              description="map_server YAML of a saved map; empty: no map, the planner plans in odom"),
        DeclareLaunchArgument("initial_x", default_value="0.0", description="AMCL's initial x in map, m"),
        DeclareLaunchArgument("initial_y", default_value="0.0", description="AMCL's initial y in map, m"),
        DeclareLaunchArgument("initial_yaw", default_value="0.0", description="AMCL's initial yaw in map, rad"),
        DeclareLaunchArgument("bringup", default_value="true", choices=["true", "false"],
                              description="Include turtlebot3_bringup's robot.launch.py (false: it runs elsewhere)"),
        OpaqueFunction(function=_nodes),
    ])
