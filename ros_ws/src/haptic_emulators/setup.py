from glob import glob

from setuptools import find_packages, setup

PACKAGE = "haptic_emulators"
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
    description="Wire-level emulators of the real devices (KRC over FRI 1.x, Net F/T over RDT, "
                "Myrmex over serial) backed by the MuJoCo world",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "haptic_emulator = haptic_emulators.emulator_node:main",
        ],
    },
)
