from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ham_agent"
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
    description="The Haptic Attention Model on the graph: agent, collector, clients",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "dataset_collector = ham_agent.collector_node:main",
            "ham_agent_node = ham_agent.agent_node:main",
            "identify_cli = ham_agent.identify_cli:main",
            "refine_cli = ham_agent.refine_cli:main",
            "online_eval_client = ham_agent.online_eval_client:main",
        ],
    },
)
