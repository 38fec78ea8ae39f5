"""The ROS 2 launch file and the Docker files, checked statically: neither ``launch`` nor Docker runs here.

The launch file is parsed with ``ast``, never imported (``launch``/``launch_ros`` are not installable from the
PyPI wheels, and no stand-ins are used). One piece of it is executed: its pure ``overrides`` function (and the
``NODES`` table it reads), compiled from the parsed file, compared with what ``hopper launch`` passes. compose.yaml
is read with yaml.safe_load; the Dockerfile's requirements filter is applied, as written, to the lock.
docker/README.md lists what this does not cover.
"""

from __future__ import annotations

import argparse
import ast
import re
from importlib import metadata
from pathlib import Path

import pytest
import yaml
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from hopper_bringup import cli
from hopper_bringup.config import NODES, default_config_path

REPO = Path(__file__).resolve().parents[2]
BRINGUP = REPO / "ros_ws" / "src" / "hopper_bringup"
LAUNCH_FILE = BRINGUP / "launch" / "hopper.launch.py"
DOCKERFILE = REPO / "docker" / "Dockerfile"
COMPOSE = REPO / "docker" / "compose.yaml"
NODE_TABLE = {name: (package, executable) for name, (package, executable, _module) in NODES.items()}

# Left to apt in the image, with the Ubuntu 24.04 (noble) version each requirement of a kept package must accept.
APT_PYTHON = {"numpy": ("python3-numpy", "1.26.4"), "pyyaml": ("python3-yaml", "6.0.1"),
              "setuptools": ("python3-setuptools", "68.1.2"), "packaging": ("python3-packaging", "24.0"),
              "pyparsing": ("python3-pyparsing", "3.1.1"), "python-dateutil": ("python3-dateutil", "2.8.2")}
# What the nodes and hopper_core import at run time (requirements.in less ROS, apt-provided and tool packages).
RUNTIME = {"pybullet", "scikit-learn", "scipy", "matplotlib", "cma", "tqdm", "gymnasium", "mcap", "mcap-ros2-support"}
DOCKER_PYTHON = {"python_version": "3.12", "python_full_version": "3.12.3", "sys_platform": "linux",
                 "platform_system": "Linux", "os_name": "posix", "platform_machine": "x86_64", "extra": ""}


@pytest.fixture(scope="module")
def launch_tree() -> ast.Module:
    return ast.parse(LAUNCH_FILE.read_text(), filename=str(LAUNCH_FILE))


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and (getattr(n.func, "id", None) == name or getattr(n.func, "attr", None) == name)]


def _module_assign(tree: ast.Module, target: str) -> ast.Assign:
    return next(n for n in tree.body if isinstance(n, ast.Assign) and [getattr(t, "id", None) for t in n.targets]
                == [target])


def _function(tree: ast.Module, name: str) -> ast.FunctionDef:
    return next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name)


# --- the launch file ---

def test_the_launch_file_starts_the_three_nodes_of_config_nodes(launch_tree):
    assert ast.literal_eval(_module_assign(launch_tree, "NODES").value) == NODE_TABLE
    (node,) = _calls(launch_tree, "Node")
    keywords = {k.arg: k.value for k in node.keywords}
    for arg in ("package", "executable", "name"):
        assert isinstance(keywords[arg], ast.Name) and keywords[arg].id == arg
    # one Node per entry of NODES: [Node(...) for name, (package, executable) in NODES.items()]
    comprehension = next(n for n in ast.walk(launch_tree) if isinstance(n, ast.ListComp) and n.elt is node)
    (generator,) = comprehension.generators
    assert ast.unparse(generator.target) == "(name, (package, executable))"
    assert ast.unparse(generator.iter) == "NODES.items()"
    # every node gets the config file first, then its overrides; the graph stops when a node exits
    assert ast.unparse(keywords["parameters"]).startswith("[config")
    assert ast.unparse(keywords["on_exit"]).startswith("Shutdown(")


def test_the_launch_file_reads_the_config_hopper_launch_reads(launch_tree):
    # default: <share of hopper_bringup>/config/hopper.yaml ...
    (join,) = [c for c in _calls(launch_tree, "join") if _calls(c, "get_package_share_directory")]
    (share,) = _calls(join, "get_package_share_directory")
    assert [a.value for a in share.args] == ["hopper_bringup"]
    parts = [ast.literal_eval(a) for a in join.args[1:]]
    package_dir = Path(str(default_config_path())).parents[1]
    assert Path(*parts) == default_config_path().relative_to(package_dir) == Path("config/hopper.yaml")
    # ... which setup.py installs from the very file default_config_path() (hopper launch's default) points at
    data_files = _setup_data_files()
    assert [BRINGUP / f for f in data_files[f"share/hopper_bringup/{parts[0]}"]] == [BRINGUP / "hopper_bringup" /
                                                                                    Path(*parts)]
    assert (BRINGUP / "hopper_bringup" / Path(*parts)).samefile(default_config_path())
    # and the launch file itself is installed where ros2 launch looks
    assert data_files["share/hopper_bringup/launch"] == [str(LAUNCH_FILE.relative_to(BRINGUP))]
    # the config is checked with the same load_config as hopper launch before any node starts
    imports = [n for n in ast.walk(launch_tree) if isinstance(n, ast.ImportFrom)
               and n.module == "hopper_bringup.config"]
    assert [a.name for n in imports for a in n.names] == ["load_config"]
    assert _calls(_function(launch_tree, "start_nodes"), "load_config")


def _setup_data_files() -> dict[str, list[str]]:
    tree = ast.parse((BRINGUP / "setup.py").read_text())
    (setup,) = _calls(tree, "setup")
    value = next(k.value for k in setup.keywords if k.arg == "data_files")
    package = ast.literal_eval(_module_assign(tree, "PACKAGE").value)
    # a list of (str, [str]) built from f-strings over PACKAGE: evaluated with nothing else in scope
    return dict(eval(compile(ast.Expression(value), "setup.py", "eval"), {"__builtins__": {}}, {"PACKAGE": package}))


def test_the_launch_file_declares_config_mode_episodes_and_scenario(launch_tree):
    declared = {c.args[0].value: {k.arg: k.value for k in c.keywords} for c in _calls(launch_tree,
                                                                                      "DeclareLaunchArgument")}
    assert set(declared) == {"config", "mode", "episodes", "scenario"}
    assert ast.unparse(declared["config"]["default_value"]) == "default_config"
    assert [ast.literal_eval(declared[a]["default_value"]) for a in ("mode", "episodes", "scenario")] == [""] * 3
    used = {c.args[0].value for c in _calls(_function(launch_tree, "start_nodes"), "LaunchConfiguration")}
    assert used == set(declared)


def _overrides(launch_tree: ast.Module):
    """The launch file's own ``overrides`` (pure Python, no launch import), compiled from the parsed file."""
    module = ast.Module(body=[_module_assign(launch_tree, "NODES"), _function(launch_tree, "overrides")],
                        type_ignores=[])
    scope: dict = {}
    exec(compile(module, str(LAUNCH_FILE), "exec"), scope)
    return scope["overrides"]


def _hopper_launch_overrides(mode: str | None, episodes: int | None, scenario: str | None = None
                             ) -> dict[str, dict]:
    """What ``hopper launch --mode M --episodes N --scenario S`` passes each node, as {node: {param: typed value}}."""
    args = cli._node_args(argparse.Namespace(mode=mode, episodes=episodes, scenario=scenario))
    params: dict[str, dict] = {}
    for node, ros_args in args.items():
        assert ros_args[0::2] == ["-p"] * (len(ros_args) // 2)
        for assignment in ros_args[1::2]:
            key, value = assignment.split(":=")
            params.setdefault(node, {})[key] = yaml.safe_load(value)  # ROS parameter typing: true, 3, realtime
    return params


@pytest.mark.parametrize("mode", [None, "lockstep", "realtime"])
@pytest.mark.parametrize("episodes", [None, 0, 3])
def test_mode_and_episodes_set_what_hopper_launch_sets(launch_tree, mode, episodes):
    ours = _overrides(launch_tree)(mode or "", "" if episodes is None else str(episodes))
    assert set(ours) == set(NODES)
    assert {node: p for node, p in ours.items() if p} == _hopper_launch_overrides(mode, episodes)


@pytest.mark.parametrize("mode", [None, "lockstep", "realtime"])
def test_scenario_sets_what_hopper_launch_sets(launch_tree, mode):
    ours = _overrides(launch_tree)(mode or "", "", "push", True)
    assert {node: p for node, p in ours.items() if p} == _hopper_launch_overrides(mode, None, "push")


def test_a_bad_mode_is_refused(launch_tree):
    with pytest.raises(ValueError, match="lockstep or realtime"):
        _overrides(launch_tree)("fast", "")


# --- the Docker files ---

def _dockerfile() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) with continuation lines joined, comment lines dropped, blanks collapsed."""
    text = re.sub(r"\\\n(\s*#[^\n]*\n)*", " ", "\n".join(
        line for line in DOCKERFILE.read_text().splitlines() if not line.lstrip().startswith("#")) + "\n")
    return [(line.split(None, 1)[0].upper(), " ".join(line.split()[1:])) for line in text.splitlines() if line.strip()]


def _installed_config() -> str:
    """The installed config inside the image: WORKDIR/install/hopper_bringup/share/hopper_bringup/config/..."""
    (workdir,) = [args for instr, args in _dockerfile() if instr == "WORKDIR"]
    relative = default_config_path().relative_to(Path(str(default_config_path())).parents[1])
    return f"{workdir}/install/hopper_bringup/share/hopper_bringup/{relative.as_posix()}"


def test_the_dockerfile_builds_on_ros_jazzy_and_runs_the_launch_file():
    instructions = _dockerfile()
    assert instructions[0] == ("FROM", "ros:jazzy-ros-base")
    assert ("COPY", "ros_ws/src /ws/src") in instructions
    runs = " ".join(args for instr, args in instructions if instr == "RUN")
    assert "source /opt/ros/jazzy/setup.bash && colcon build" in runs
    assert f"ros2 launch --show-args hopper_bringup {LAUNCH_FILE.name}" in runs
    cmd = next(args for instr, args in instructions if instr == "CMD")
    assert yaml.safe_load(cmd) == ["ros2", "launch", "hopper_bringup", LAUNCH_FILE.name]
    entrypoint = yaml.safe_load(next(args for instr, args in instructions if instr == "ENTRYPOINT"))
    assert "source /ws/install/setup.bash" in entrypoint[2] and entrypoint[2].endswith('exec "$@"')


def _requirements_filter() -> re.Pattern:
    runs = " ".join(args for instr, args in _dockerfile() if instr == "RUN")
    (expression,) = re.findall(r"grep -v -i -E '([^']+)'\s+/tmp/requirements\.txt", runs)
    return re.compile(expression, re.IGNORECASE)


def _names(lines: list[str]) -> set[str]:
    return {canonicalize_name(Requirement(line).name) for line in lines if line.strip() and not line.startswith("#")}


def test_the_docker_requirements_leave_ros_and_the_apt_python_to_apt():
    dropped = _requirements_filter()
    lock = (REPO / "requirements.txt").read_text().splitlines()
    kept = _names([line for line in lock if not dropped.search(line)])
    assert not [name for name in kept if name.startswith("ros-")]
    assert not kept & set(APT_PYTHON)
    assert set(RUNTIME) <= kept, "a package the graph imports is filtered out"
    # every top-level requirement left out is ROS, left to apt, or a build/test/lint tool
    top_level = _names((REPO / "requirements.in").read_text().splitlines())
    tools = {"wheel", "colcon-common-extensions", "pytest", "pytest-timeout", "hypothesis", "ruff", "rosbags",
             "ray", "optuna"}  # and the optional Ray extra
    assert {n for n in top_level - kept if not n.startswith("ros-")} <= set(APT_PYTHON) | tools
    # the apt packages named in the Dockerfile are the ones left to apt
    runs = " ".join(args for instr, args in _dockerfile() if instr == "RUN")
    assert all(f" {apt_name}" in runs for apt_name, _version in APT_PYTHON.values())


def test_the_kept_packages_need_nothing_the_image_lacks():
    """pip runs with --no-deps: each kept package's requirements must be kept or come from apt, at apt's version."""
    dropped = _requirements_filter()
    kept = _names([line for line in (REPO / "requirements.txt").read_text().splitlines() if not dropped.search(line)])
    for name in kept:
        for text in metadata.requires(name) or []:
            requirement = Requirement(text)
            if requirement.marker is not None and not requirement.marker.evaluate(DOCKER_PYTHON):
                continue
            needed = canonicalize_name(requirement.name)
            if needed in APT_PYTHON:
                assert Version(APT_PYTHON[needed][1]) in requirement.specifier, f"{name} needs {requirement}"
            else:
                assert needed in kept, f"{name} needs {requirement}, which the image does not install"


def test_compose_runs_one_service_per_node_with_the_config():
    compose = yaml.safe_load(COMPOSE.read_text())
    services = compose["services"]
    assert set(services) == set(NODES)
    config = _installed_config()
    for name, service in services.items():
        package, executable = NODE_TABLE[name]
        assert service["command"] == ["ros2", "run", package, executable, "--ros-args", "--params-file", config]
        # one image, built from this Dockerfile; host network, IPC and PID so the DDS participants find each other
        assert service["build"] == {"context": "..", "dockerfile": "docker/Dockerfile"}
        assert (COMPOSE.parent / service["build"]["context"] / service["build"]["dockerfile"]).resolve() == DOCKERFILE
        assert service["image"] == services["hopper_sim"]["image"]
        assert (service["network_mode"], service["ipc"], service["pid"]) == ("host", "host", "host")
        assert service["environment"]["ROS_DOMAIN_ID"] == "${ROS_DOMAIN_ID:-0}"
