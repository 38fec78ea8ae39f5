"""The robot description: one parameter structure, a URDF rendered from it, validation with clear errors."""

import math

import pytest

from hopper_core.robot.bullet import pybullet
from hopper_core.robot.model import JOINT_NAMES, render_urdf, shipped_urdf_path
from hopper_core.robot.params import DEFAULT_PARAMS


def test_shipped_urdf_is_the_rendering_of_the_default_parameters():
    # If this fails, parameters changed without `make urdf`.
    assert shipped_urdf_path().read_text() == render_urdf(DEFAULT_PARAMS)


def test_urdf_loads_with_the_documented_joints_masses_and_limits():
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        robot = pybullet.loadURDF(str(shipped_urdf_path()), flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
                                  physicsClientId=cid)
        n = pybullet.getNumJoints(robot, physicsClientId=cid)
        infos = [pybullet.getJointInfo(robot, j, physicsClientId=cid) for j in range(n)]
        assert tuple(i[1].decode() for i in infos) == JOINT_NAMES
        assert [i[2] for i in infos] == [pybullet.JOINT_REVOLUTE, pybullet.JOINT_REVOLUTE, pybullet.JOINT_PRISMATIC]
        assert infos[0][8:10] == pytest.approx((-math.pi / 4, math.pi / 4), abs=1e-6)
        assert infos[2][8:10] == pytest.approx((0.0, DEFAULT_PARAMS.leg_stroke), abs=1e-6)
        masses = [pybullet.getDynamicsInfo(robot, link, physicsClientId=cid)[0] for link in range(-1, n)]
        assert sum(masses) == pytest.approx(DEFAULT_PARAMS.total_mass)
        inertia = pybullet.getDynamicsInfo(robot, -1, physicsClientId=cid)[2]
        assert inertia[0] == pytest.approx(10 / 12 * (0.6**2 + 0.1**2), rel=1e-5)
    finally:
        pybullet.disconnect(physicsClientId=cid)


def test_nominal_stance_time_is_half_a_spring_period():
    p = DEFAULT_PARAMS
    assert p.nominal_stance_time == pytest.approx(math.pi * math.sqrt(p.total_mass / p.spring_stiffness))
    assert 0.15 < p.nominal_stance_time < 0.25


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"spring_stiffness": -1.0}, "spring_stiffness must be > 0"),
        ({"body_mass": float("nan")}, "body_mass must be finite"),
        ({"foot_friction": -0.1}, "foot_friction must be >= 0"),
        ({"leg_stroke": 0.7}, "leg_stroke"),
        ({"wingspan": 1.0}, "unknown hopper parameter(s): wingspan"),
    ],
)
def test_bad_parameters_are_rejected_with_the_name_of_the_problem(change, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        DEFAULT_PARAMS.with_changes(**change)


def test_gui_without_a_display_fails_with_a_clear_error(monkeypatch):
    from hopper_core.robot.sim import HopperSim

    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="needs a display"):
        HopperSim(gui=True)
