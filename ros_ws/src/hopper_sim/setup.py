"""hopper_sim: an ament_python package that is also pip-installable (editable) into the project's venv."""

from setuptools import find_packages, setup

PACKAGE = "hopper_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Hopper gain scheduling maintainers",
    maintainer_email="maintainers@hopper-gains.dev",
    description="hopper_sim_node: the PyBullet hopper on ROS 2 topics with simulated time.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "hopper_sim_node = hopper_sim.sim_node:main",
        ],
    },
)
