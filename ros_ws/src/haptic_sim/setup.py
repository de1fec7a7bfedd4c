from glob import glob

from setuptools import find_packages, setup

PACKAGE = "haptic_sim"
DATA_DIRS = ['config']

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
    description="MuJoCo simulator node of the haptic-glance stack",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = haptic_sim.sim_node:main",
        ],
    },
)
