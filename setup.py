from glob import glob

from setuptools import find_packages, setup

PACKAGE = "bomp_ros"
# What the library (bomp_core, and `bomp plan` / `bomp bench` on it) imports.
LIBRARY = ["numpy", "scipy", "shapely", "casadi", "pyyaml"]
# What only some entry points import: `bomp plot`, `bomp demo` and `bomp bench --plot` draw
# (plot); the `sim` node runs pybullet (sim); the `planner` and `sim` nodes need ROS 2 Jazzy,
# which a ROS machine has from apt and a plain venv from the ros-jazzy-* wheels (requirements.txt);
# `bomp bench --methods ompl-...` runs OMPL's planners, `bomp bench --workers N` runs the cases
# on Dask with a tqdm progress bar (bench).
EXTRAS = {
    "plot": ["matplotlib"],
    "bench": ["ompl", "dask", "distributed", "tqdm"],
    "sim": ["pybullet", "rosbags"],
    "ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
    "test": ["pytest", "pytest-xdist", "hypothesis"],
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["bomp_core", "bomp_core.*", "bomp_ros", "bomp_ros.*", "sim", "sim.*"]),
    package_data={"bomp_core": ["py.typed", "scenarios/*.yaml", "maps/*.yaml", "maps/*.pgm"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/rviz", glob("rviz/*.rviz")),
    ],
    install_requires=LIBRARY,
    extras_require=EXTRAS,
    zip_safe=False,  # bomp_core reads its scenarios and maps from files beside its modules
    maintainer="bomp_ros developers",
    maintainer_email="dev@bomp-ros.invalid",
    description="BOMP bilevel optimal motion planning for ROS 2",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bomp = bomp_core.cli.main:main",
            "planner = bomp_ros.ros.planner_main:main",
            "sim = sim.sim_node:main",
            "scan_obstacles = bomp_ros.perception.node:main",
        ],
    },
)
