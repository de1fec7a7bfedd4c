from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ham_learning"
DATA_DIRS = ["config", "models"]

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
    description="The Haptic Attention Model and its learning, without ROS",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ham_train = ham_learning.train_cli:main",
            "ham_eval = ham_learning.evaluate:main_eval",
            "ham_plot = ham_learning.evaluate:main_plot",
        ],
    },
)
