from glob import glob

from setuptools import find_packages, setup

PACKAGE = "bomp_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["bomp_core", "bomp_core.*", "bomp_ros", "bomp_ros.*", "sim", "sim.*"]),
    package_data={"bomp_core": ["scenarios/*.yaml", "maps/*.yaml", "maps/*.pgm"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "shapely", "casadi", "pyyaml"],
    zip_safe=True,
    maintainer="bomp_ros developers",
    maintainer_email="dev@bomp-ros.invalid",
    description="BOMP bilevel optimal motion planning for ROS 2",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bomp = bomp_core.cli.main:main",
            "planner = bomp_ros.planner_node:main",
            "sim = sim.sim_node:main",
        ],
    },
)
