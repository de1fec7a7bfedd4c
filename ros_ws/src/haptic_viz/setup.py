from glob import glob

from setuptools import find_packages, setup

PACKAGE = "haptic_viz"
DATA_DIRS = ["config"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ]
    + [(f"share/{PACKAGE}/{d}", glob(f"{d}/*.*")) for d in DATA_DIRS],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="haptic-glance developers",
    maintainer_email="dev@haptic-glance.org",
    description="What viewers need: /tf, /robot_description, tactile views, a Foxglove bridge",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "robot_state_publisher = haptic_viz.robot_state_publisher_node:main",
            "tactile_viz = haptic_viz.tactile_viz_node:main",
            "foxglove_bridge = haptic_viz.foxglove_bridge_node:main",
        ],
    },
)
