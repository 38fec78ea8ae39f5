"""The graph's YAML configuration: where it is, and checking it before any node starts."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from hopper_ros import interfaces as hi

NODES = {
    hi.SIM_NODE: ("hopper_sim", "hopper_sim_node", "hopper_sim.parameters"),
    hi.CONTROLLER_NODE: ("raibert_controller", "raibert_controller_node", "raibert_controller.parameters"),
    hi.SCHEDULER_NODE: ("q_scheduler", "q_scheduler_node", "q_scheduler.parameters"),
}
"""node name -> (package, executable, module with the node's PARAMS)."""

STANDARD_PARAMETERS = {"use_sim_time", "start_type_description_service"}
"""Parameters every rclpy node declares (``hopper param dump`` writes them too)."""


class ConfigError(ValueError):
    """The configuration cannot be used; the message names the file and the problem."""


def default_config_path() -> Path:
    """The config shipped in hopper_bringup (share/hopper_bringup/config/hopper.yaml once installed)."""
    return Path(str(resources.files("hopper_bringup").joinpath("config/hopper.yaml")))


def known_parameters(node: str) -> set[str]:
    """The parameters a node declares (read from its module, so the check cannot drift from the code)."""
    import importlib

    module = importlib.import_module(NODES[node][2])
    return {spec.name for spec in module.PARAMS} | STANDARD_PARAMETERS


def load_config(path: Path) -> dict[str, dict[str, Any]]:
    """Read and check a config: node name -> parameters. Raises :class:`ConfigError` naming the problem."""
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of node names to parameters, got {type(data).__name__}")
    config: dict[str, dict[str, Any]] = {}
    for key, section in data.items():
        node = key.lstrip("/") if isinstance(key, str) else key  # "/raibert_controller", as param dump writes it
        if node not in NODES:
            raise ConfigError(f"{path}: unknown node {node!r}; the nodes are {', '.join(NODES)}")
        if not isinstance(section, dict) or set(section) != {"ros__parameters"} \
                or not isinstance(section["ros__parameters"], dict):
            raise ConfigError(f"{path}: {node} must hold exactly one mapping, ros__parameters")
        params = section["ros__parameters"]
        unknown = set(params) - known_parameters(node)
        if unknown:  # names may be any YAML key (0, null, a line break): as written, quoted if not printable
            names = sorted(str(n) if str(n).isprintable() else repr(str(n)) for n in unknown)
            raise ConfigError(f"{path}: unknown parameter(s) for {node}: {', '.join(names)}")
        config[node] = params
    return config
