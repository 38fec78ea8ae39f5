"""hopper_experiments: an ament_python package that is also a plain pip-installable library."""

from setuptools import find_packages, setup

PACKAGE = "hopper_experiments"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    # the Ray backend (--backend ray) and `hopper sweep` (Ray Tune, Optuna search); the local backend needs neither
    extras_require={"ray": ["ray[tune]>=2.61", "optuna>=5.1"]},
    zip_safe=False,
    maintainer="Hopper gain scheduling maintainers",
    maintainer_email="maintainers@hopper-gains.dev",
    description="Experiments on the hopper core: the report's reproduction, wear, statistics, pictures, Gymnasium.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={"console_scripts": ["hopper-demo = hopper_experiments.demo:main"]},
)
