from glob import glob

from setuptools import find_packages, setup

package_name = "rsrl_agent_node"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
        ("share/" + package_name + "/config", glob("config/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="rsrl developers",
    maintainer_email="rsrl@example.org",
    description="rsrl agent node: online R-REINFORCE / R-AC (and their risk-neutral counterparts) over topics.",
    license="MIT",
    entry_points={
        "console_scripts": [
            "agent_node = rsrl_agent_node.node:main",
            "policy_node = rsrl_agent_node.policy_node:main",
        ],
    },
)
