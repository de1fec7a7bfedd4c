from glob import glob

from setuptools import find_packages, setup

PACKAGE = "haptic_drivers"
DATA_DIRS = ["config", "krl"]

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
    description=("Driver side of haptic-glance: the LWR4 (FRI), Net F/T (RDT) and Myrmex "
                 "drivers, the mock driver and sensor adapters"),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "mock_driver = haptic_drivers.mock_driver_node:main",
            "myrmex_adapter = haptic_drivers.myrmex_adapter_node:main",
            "ft_adapter = haptic_drivers.ft_adapter_node:main",
            "fri_driver = haptic_drivers.fri_driver_node:main",
            "netft_driver = haptic_drivers.netft_driver_node:main",
            "myrmex_driver = haptic_drivers.myrmex_driver_node:main",
        ],
    },
)
