"""The packages' layering: what each part may import, checked on the source (imports) and in fresh processes."""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "ros_ws" / "src"
CORE = SRC / "hopper_core" / "hopper_core"
LAYERS = ("robot", "control", "task", "learning")
"""hopper_core's subpackages in order: each may import only those before it."""
NODE_MODULES = ("hopper_sim.sim_node", "raibert_controller.controller_node", "q_scheduler.scheduler_node")
HEAVY = {"matplotlib", "cma", "gymnasium", "scipy", "PIL", "tqdm", "hopper_experiments"}
"""What a node process has no use for (imported by the experiments, never by what a node runs)."""


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports, at any depth of the file (lazy imports inside functions included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def modules_after_import(module: str) -> set[str]:
    """The top-level packages loaded by importing ``module`` in a fresh interpreter."""
    code = f"import importlib, json, sys; importlib.import_module({module!r}); print(json.dumps(sorted(sys.modules)))"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return {name.split(".")[0] for name in json.loads(run.stdout)}


@pytest.mark.parametrize("layer", LAYERS)
def test_a_core_layer_imports_only_the_layers_before_it_and_no_ros(layer):
    allowed = {f"hopper_core.{name}" for name in LAYERS[:LAYERS.index(layer) + 1]}
    for path in sorted((CORE / layer).glob("*.py")):
        for name in imported_modules(path):
            if name.startswith("hopper_core."):
                assert ".".join(name.split(".")[:2]) in allowed, f"{path.name} imports {name}"
            assert name.split(".")[0] not in {"rclpy", "hopper_ros", "hopper_experiments", "matplotlib", "gymnasium"}, \
                f"{path.name} imports {name}"


def test_only_the_simulation_imports_pybullet():
    importers = {path.relative_to(CORE).as_posix() for path in CORE.rglob("*.py")
                 if any(name.split(".")[0] == "pybullet" for name in imported_modules(path))}
    assert importers == {"robot/bullet.py"}  # robot/sim.py uses it through bullet.py


@pytest.mark.parametrize("module", NODE_MODULES)
def test_a_node_imports_only_what_it_runs(module):
    loaded = modules_after_import(module)
    assert not loaded & HEAVY, sorted(loaded & HEAVY)
    assert "rclpy" in loaded and "hopper_core" in loaded  # the check itself sees imports


def test_the_learners_and_the_controller_run_without_pybullet():
    for module in ("hopper_core.learning.online", "hopper_core.learning.batch", "hopper_core.learning.fqi",
                   "hopper_core.learning.imitation", "hopper_core.learning.retune", "hopper_core.control.controller"):
        assert "pybullet" not in modules_after_import(module), module


ROS_PACKAGE = ("rclpy", "rcl_interfaces", "builtin_interfaces", "launch", "launch_ros", "ament_index_python")


def ros_or_project_dependency(module: str) -> str | None:
    """The package.xml name of a module's package if it is a ROS package or one of this workspace's, else None."""
    top = module.split(".")[0]
    if top in ROS_PACKAGE or top.endswith(("_msgs", "_srvs")) or (SRC / top / "package.xml").exists():
        return top
    return None


@pytest.mark.parametrize("package", sorted(p.parent.name for p in SRC.glob("*/package.xml")))
def test_a_package_declares_the_ros_and_workspace_packages_it_imports(package):
    declared = set(re.findall(r"<exec_depend>([\w-]+)</exec_depend>", (SRC / package / "package.xml").read_text()))
    used = {dependency for path in (SRC / package).rglob("*.py") if "egg-info" not in str(path)
            for name in imported_modules(path) if (dependency := ros_or_project_dependency(name))}
    assert used - {package} <= declared, f"{package}/package.xml lacks {sorted(used - {package} - declared)}"


def test_what_a_ray_cluster_receives_imports_no_ros():
    """The packages sent to a Ray cluster's workers with the job (docs/distributed.md) run without ROS."""
    from hopper_experiments.experiment_cli import SHIPPED

    assert SHIPPED == ("hopper_core", "hopper_experiments")
    for package in SHIPPED:
        for path in sorted((SRC / package / package).rglob("*.py")):
            for name in imported_modules(path):
                assert ros_or_project_dependency(name) in (None, *SHIPPED), f"{path.name} imports {name}"
