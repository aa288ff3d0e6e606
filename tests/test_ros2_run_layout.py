"""`ros2 run bomp_ros planner` works after `colcon build`: the executable lands in
<install>/bomp_ros/lib/bomp_ros/planner, ament_index finds it the way ros2run does, and it starts,
talks DDS, and on SIGINT stops cleanly with a final zero cmd_vel. (ros2cli itself is not
installable here, so its lookup is repeated: get_package_prefix → <prefix>/lib/<package>.)"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from ament_index_python.packages import get_package_prefix
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from bomp_ros.ros.conversions import status_values

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "bomp_ros"


def colcon_build(tmp_path: Path, env: dict) -> Path:
    colcon = Path(sys.executable).parent / "colcon"
    install = tmp_path / "install"
    cmd = [str(colcon), "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(ROOT),
           "--build-base", str(tmp_path / "build"), "--install-base", str(install)]
    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"colcon build failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return install


def ros2run_executable(package: str, name: str) -> Path:
    """ros2run's lookup (ros2pkg.api.get_executable_paths): executable files named `name` in
    <prefix>/lib/<package>."""
    base = Path(get_package_prefix(package)) / "lib" / package
    found = [p for p in base.glob(name) if p.is_file() and os.access(p, os.X_OK)]
    assert len(found) == 1, f"{name} in {base}: {found}"
    return found[0]


def wait_for_text(path: Path, text: str, timeout_s: float, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in path.read_text():
        assert proc.poll() is None, f"planner exited early:\n{path.read_text()}"
        assert time.monotonic() < deadline, f"no {text!r} in the planner's output:\n{path.read_text()}"
        time.sleep(0.1)


def test_colcon_build_gives_an_executable_ros2_run_finds(tmp_path, ros_domain, monkeypatch):
    env = dict(os.environ)
    install = colcon_build(tmp_path, env)
    site = install / PACKAGE / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    # What `source install/setup.bash` would add.
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{install / PACKAGE}{os.pathsep}{os.environ.get('AMENT_PREFIX_PATH', '')}")
    run_env = dict(os.environ, PYTHONPATH=f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
                   PYTHONUNBUFFERED="1")

    assert Path(get_package_prefix(PACKAGE)) == install / PACKAGE
    exe = ros2run_executable(PACKAGE, "planner")
    assert exe == install / PACKAGE / "lib" / PACKAGE / "planner"
    params = Path(get_package_prefix(PACKAGE)) / "share" / PACKAGE / "config" / "burger.yaml"
    assert params.is_file()

    log = tmp_path / "planner.log"
    with log.open("w") as out:
        proc = subprocess.Popen([str(exe), "--ros-args", "--params-file", str(params),
                                 "-p", "replan_position_tolerance_m:=0.04", "-p", "robot_model:=waffle_pi",
                                 # No idle zero stream, so the last zero seen is the shutdown's.
                                 "-p", "stop_publish_s:=0.0"],
                                cwd=tmp_path, env=run_env, stdout=out, stderr=subprocess.STDOUT)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        wait_for_text(log, "ready:", 30.0, proc)
        text = log.read_text()
        assert "robot_model waffle_pi" in text and "replan beyond 0.04 m" in text
        statuses, commands = [], []
        node = Node("layout_probe", context=context)
        node.create_subscription(DiagnosticArray, "bomp/status", lambda m: statuses.append(status_values(m)), 10)
        node.create_subscription(TwistStamped, "cmd_vel", commands.append, 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while not statuses and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert statuses and statuses[-1]["state"] == "idle" and statuses[-1]["robot_model"] == "waffle_pi"

        # The zero command on shutdown can only arrive over a matched connection: wait for it.
        settle = time.monotonic() + 10.0
        while node.count_publishers("cmd_vel") == 0 and time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
        assert node.count_publishers("cmd_vel") > 0, "the planner's cmd_vel publisher was never discovered"
        for _ in range(10):
            executor.spin_once(timeout_sec=0.05)
        n_before = len(commands)
        proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        # The node waits for the zero to be acknowledged before it exits; a spin takes one callback.
        drain = time.monotonic() + 2.0
        while len(commands) == n_before and time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.05)
        assert proc.returncode == 0, log.read_text()
        assert "stopped: zero velocity sent" in log.read_text()
        final = commands[n_before:]
        assert final and final[-1].twist.linear.x == 0.0 and final[-1].twist.angular.z == 0.0
        assert "Traceback" not in log.read_text()
        executor.shutdown()
        node.destroy_node()
    finally:
        if proc.poll() is None:
            proc.kill()
        rclpy.shutdown(context=context)
