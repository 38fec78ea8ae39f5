"""hopper_core: an ament_python package that is also a plain pip-installable library."""

from setuptools import find_packages, setup

PACKAGE = "hopper_core"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["urdf/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="Hopper gain scheduling maintainers",
    maintainer_email="maintainers@hopper-gains.dev",
    description="Raibert hopper model, simulation, controller, episodes, evaluation and learning (no ROS).",
    license="Apache-2.0",
    python_requires=">=3.11",
)
