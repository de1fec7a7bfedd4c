from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ham_agent"
DATA_DIRS = ['config', 'data', 'models']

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
    description="Haptic Attention Model agent",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dataset_collector = ham_agent.collector_node:main",
            "dataset_atlas = ham_agent.atlas:main",
            "dataset_forces = ham_agent.force_map:main",
            "ham_train = ham_agent.train:main",
            "ham_eval = ham_agent.evaluate:main_eval",
            "ham_plot = ham_agent.evaluate:main_plot",
            "ham_agent_node = ham_agent.agent_node:main",
            "identify_cli = ham_agent.identify_cli:main",
            "refine_cli = ham_agent.refine_cli:main",
            "online_eval_client = ham_agent.online_eval_client:main",
        ],
    },
)
