from setuptools import find_packages, setup

package_name = "rsrl_gym"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="rsrl developers",
    maintainer_email="rsrl@example.org",
    description="The rsrl env node as a Gymnasium environment: any Gymnasium agent trains over ROS topics.",
    license="MIT",
)
