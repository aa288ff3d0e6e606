"""The planner with the headless TurtleBot3 simulator, for a ROS 2 Jazzy machine.

    ros2 launch bomp_ros sim.launch.py robot_model:=waffle_pi real_time_factor:=2.0
    ros2 topic pub --once goal_pose geometry_msgs/msg/PoseStamped \
      "{header: {frame_id: odom}, pose: {position: {x: 0.75, y: 0.75}, orientation: {z: 0.7071068, w: 0.7071068}}}"

The simulator publishes /clock, odom, ground_truth/odom and obstacles and drives on cmd_vel; the
planner runs on sim time. Both share one namespace (argument `namespace`), so every relative topic
matches. The `launch` package is not installable in this repo's .venv; tests/test_launch_sim.py
checks this file without importing it.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from bomp_core.model.scenario import SCENARIO_DIR

PACKAGE = "bomp_ros"
# Planner parameter files per robot model, in share/bomp_ros/config.
PARAM_FILES = {"burger": "burger.yaml", "waffle_pi": "waffle_pi.yaml"}
# The paper's TurtleBot3 scene, shipped with bomp_core (bomp_core/scenarios).
DEFAULT_SCENARIO = "tb3_experiment.yaml"


def _nodes(context):
    model = LaunchConfiguration("robot_model").perform(context)
    stamped = LaunchConfiguration("cmd_vel_stamped").perform(context).lower() in ("true", "1")
    params = os.path.join(get_package_share_directory(PACKAGE), "config", PARAM_FILES[model])
    scenario = LaunchConfiguration("scenario").perform(context)
    if os.sep not in scenario:
        scenario = str(SCENARIO_DIR / scenario)  # a bundled scenario by file name; the sim takes a path
    namespace = LaunchConfiguration("namespace")
    sim = Node(
        package=PACKAGE, executable="sim", name="sim", namespace=namespace, output="screen",
        parameters=[{
            "scenario": scenario,
            "robot_model": model,
            "real_time_factor": float(LaunchConfiguration("real_time_factor").perform(context)),
            "cmd_vel_stamped": stamped,
        }],
    )
    planner = Node(
        package=PACKAGE, executable="planner", name="bomp_planner", namespace=namespace, output="screen",
        parameters=[params, {"use_sim_time": True, "cmd_vel_stamped": stamped}],
    )
    return [sim, planner]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("robot_model", default_value="burger", choices=sorted(PARAM_FILES),
                              description="TurtleBot3 model for the simulator and the planner"),
        DeclareLaunchArgument("scenario", default_value=DEFAULT_SCENARIO,
                              description="Scenario for the simulator: a file name in bomp_core/scenarios, or a path"),
        DeclareLaunchArgument("real_time_factor", default_value="1.0",
                              description="Simulated seconds per wall-clock second"),
        DeclareLaunchArgument("cmd_vel_stamped", default_value="true", choices=["true", "false"],
                              description="TwistStamped (Jazzy TurtleBot3) or Twist on cmd_vel"),
        DeclareLaunchArgument("namespace", default_value="", description="Namespace of both nodes"),
        OpaqueFunction(function=_nodes),
    ])
