"""hopper_bringup: an ament_python package that is also pip-installable (editable) into the project's venv."""

from setuptools import find_packages, setup

PACKAGE = "hopper_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["config/*.yaml", "schedules/*.npz"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", [f"{PACKAGE}/config/hopper.yaml"]),
        (f"share/{PACKAGE}/launch", ["launch/hopper.launch.py"]),  # ros2 launch hopper_bringup hopper.launch.py
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Hopper gain scheduling maintainers",
    maintainer_email="maintainers@hopper-gains.dev",
    description="Configuration of the hopper graph and the hopper command (launch, demo, topic, node, param).",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={"console_scripts": ["hopper = hopper_bringup.cli:main"]},
)
