"""The planner node's executable (`ros2 run bomp_ros planner`): `bomp_ros.ros.planner_node.PlannerNode`
spun until Ctrl-C or SIGTERM, then stopped with a final zero command."""

from __future__ import annotations

import signal

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.signals import SignalHandlerOptions

from bomp_ros.params import ConfigError
from bomp_ros.ros.planner_node import NODE_NAME, PlannerNode


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # SIGTERM ends the node like SIGINT: through stop(), with a zero command


def main(args: list[str] | None = None) -> int:
    # Not rclpy's signal handler (it shuts the context down before the final zero): KeyboardInterrupt.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # also when started with SIGINT ignored (`cmd &`)
    signal.signal(signal.SIGTERM, _interrupt)
    node = None
    code = 0
    try:
        node = PlannerNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # Ctrl-C or context shutdown is a normal stop: `finally` sends zero velocity
    except ConfigError as exc:
        get_logger(NODE_NAME).fatal(f"invalid parameters: {exc}")
        code = 1
    finally:
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
