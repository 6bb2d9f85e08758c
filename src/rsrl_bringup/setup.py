from glob import glob

from setuptools import find_packages, setup

package_name = "rsrl_bringup"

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
    description="rsrl bringup: the rsrl command line (launch the node graph, batched sweeps, Rerun replay), launch files and configs.",
    license="MIT",
    entry_points={
        "console_scripts": [
            "rsrl = rsrl_bringup.cli:main",
            "env_agent = rsrl_bringup.env_agent:main",
        ],
    },
)
