from glob import glob

from setuptools import find_packages, setup

PACKAGE = "haptic_bringup"
DATA_DIRS = ['config', 'launch', 'graphs']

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
    description="Launcher, graphs and parameters of the haptic-glance stack",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "haptic_sim_render = haptic_bringup.render:main",
            "haptic_launch = haptic_bringup.launcher:main",
            "graph_monitor = haptic_bringup.graph_monitor:main",
            "collect_dataset = haptic_bringup.collect:main",
            "ham_online_eval = haptic_bringup.online_eval:main",
            "refine_cluster = haptic_bringup.refine_cluster:main",
            "driver_conformance = haptic_bringup.conformance:main",
            "wait_for_driver = haptic_bringup.wait_for_driver:main",
        ],
    },
)
