from glob import glob

from setuptools import find_packages, setup

package_name = "rsrl_env_node"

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
    description="rsrl environment node: CartPole and Acrobot (gymnasium physics) over topics, with a live pole_length parameter.",
    license="MIT",
    entry_points={
        "console_scripts": [
            "env_node = rsrl_env_node.node:main",
        ],
    },
)
