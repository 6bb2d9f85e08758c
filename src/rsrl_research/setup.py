from glob import glob

from setuptools import find_packages, setup

package_name = "rsrl_research"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="rsrl developers",
    maintainer_email="rsrl@example.org",
    description="rsrl research engine: batched in-process sweeps of the paper's protocol, claims report, figures.",
    license="MIT",
)
