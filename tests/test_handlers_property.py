"""Property tests (hypothesis) over the pure parts of the nodes' message and config handlers.

Whatever arrives on a topic or in a config file, these functions either return a value or raise the documented
error (ValueError, of which LayoutError and ConfigError are subclasses); a node catches exactly that and warns,
so no input can make a node raise. Deterministic (derandomize) and fast.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from hopper_bringup.config import ConfigError, load_config
from hopper_core.gains import GAIN_NAMES, GAIN_RANGES, HAND_TUNED, Gains
from hopper_core.model import JOINT_NAMES
from hopper_core.qfunction import QFileError, RBFQFunction
from hopper_core.types import JointCommand, Observation
from hopper_ros import interfaces as hi
from hopper_sim.sim_node import _stamp_or_none

PROPERTY = settings(derandomize=True, max_examples=150, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([0.0, -0.0, 1.0, 0.08, 30.0, 0.1, 1e300])
KNOWN_LABELS = (*GAIN_NAMES, *JOINT_NAMES, *hi.BOUND_FIELDS, "stamp", "", "K_FOOT", "k_foot ")
LABELS = st.sampled_from(KNOWN_LABELS) | st.text(max_size=12)


@st.composite
def labelled_vectors(draw, near: tuple[str, ...] | None = None) -> Float64MultiArray:
    """Any Float64MultiArray; with ``near``, mostly ones that are close to that layout (so deeper checks run)."""
    if near is not None and draw(st.booleans()):
        labels = list(near)
        if draw(st.booleans()):  # perturb: drop, add, swap or rename one label
            how = draw(st.sampled_from(["drop", "add", "swap", "rename"]))
            i = draw(st.integers(0, len(labels) - 1))
            if how == "drop":
                del labels[i]
            elif how == "add":
                labels.insert(i, draw(LABELS))
            elif how == "swap":
                j = draw(st.integers(0, len(labels) - 1))
                labels[i], labels[j] = labels[j], labels[i]
            else:
                labels[i] = draw(LABELS)
        offset = draw(st.sampled_from([0, 1, 1, 2, 2**32 - 1]))
        n = max(0, len(labels) + min(offset, 2) + draw(st.sampled_from([0, 0, 0, -1, 1])))
        if offset < 2**31 and draw(st.booleans()):
            in_range = [draw(st.floats(*GAIN_RANGES[g])) for g in GAIN_NAMES]
            data = [draw(st.sampled_from([0.0, 1e9, 5e8 + 0.5, -1.0, math.nan, math.inf]))] * min(offset, 1)
            data += (in_range * (n // 3 + 1))[: max(0, n - len(data))]
        else:
            data = draw(st.lists(FLOATS, min_size=n, max_size=n))
    else:
        labels = draw(st.lists(LABELS, max_size=20))
        offset = draw(st.integers(0, 2**32 - 1) | st.integers(0, 3))
        data = draw(st.lists(FLOATS, max_size=25))
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=draw(st.integers(0, 2**32 - 1) | st.just(1)),
                                          stride=1) for label in labels]
    msg.layout.data_offset = offset
    msg.data = data
    return msg


@PROPERTY
@given(labelled_vectors(near=GAIN_NAMES))
def test_gains_messages_give_in_range_gains_or_a_value_error(msg):
    try:
        gains, tag = hi.msg_to_gains(msg)
    except ValueError as exc:  # LayoutError is one
        assert str(exc)  # the warning names the problem
        return
    assert isinstance(gains, Gains) and isinstance(tag, int)
    for name in GAIN_NAMES:
        low, high = GAIN_RANGES[name]
        assert low <= getattr(gains, name) <= high
    assert hi.msg_to_gains(hi.gains_to_msg(gains, tag))[0] == gains  # what was accepted round-trips


@PROPERTY
@given(labelled_vectors(near=JOINT_NAMES), st.permutations(JOINT_NAMES))
def test_command_messages_give_finite_commands_or_a_layout_error(msg, joints):
    for order in (JOINT_NAMES, tuple(joints)):
        try:
            stamp, command = hi.msg_to_command(msg, order)
        except hi.LayoutError as exc:
            assert str(exc)
        except ValueError as exc:  # JointCommand's own check (cannot happen after the layout check)
            pytest.fail(f"msg_to_command raised a plain ValueError, not a LayoutError: {exc}")
        else:
            assert isinstance(stamp, int) and stamp >= 0
            assert isinstance(command, JointCommand) and np.all(np.isfinite(command.as_array()))
        # the sim's fallback: the stamp of a rejected command, if readable (never raises)
        fallback = _stamp_or_none(msg)
        assert fallback is None or (isinstance(fallback, int) and fallback >= 0)


@PROPERTY
@given(labelled_vectors(near=hi.BOUND_FIELDS))
def test_bound_messages_parse_or_raise_a_value_error(msg):
    try:
        bound = hi.BoundMessage.from_msg(msg)
    except ValueError as exc:
        assert str(exc)
        return
    assert isinstance(bound.gains, Gains) and np.all(np.isfinite(bound.state))
    assert bound.state.shape == (6,)
    again = hi.BoundMessage.from_msg(bound.to_msg())
    assert list(again.to_msg().data) == list(bound.to_msg().data)  # what was accepted round-trips


@PROPERTY
@given(labelled_vectors(), st.lists(LABELS, max_size=5), st.sampled_from([None, True, False]))
def test_read_labelled_vector_returns_finite_named_values_or_a_layout_error(msg, labels, stamped):
    for expected in (labels, [d.label for d in msg.layout.dim]):
        try:
            stamp, values = hi.read_labelled_vector(msg, expected, stamped)
        except hi.LayoutError as exc:
            assert str(exc)
            continue
        assert len(values) == len(expected) and np.all(np.isfinite(values))
        assert stamp is None or (isinstance(stamp, int) and stamp >= 0)


@st.composite
def state_pairs(draw) -> tuple[JointState, Odometry]:
    joints = JointState()
    joints.header.stamp.sec = draw(st.integers(-(2**31), 2**31 - 1))
    joints.header.stamp.nanosec = draw(st.integers(0, 2**32 - 1))
    joints.name = draw(st.just(list(JOINT_NAMES)) | st.lists(LABELS, max_size=4))
    joints.position = draw(st.lists(FLOATS, max_size=5))
    joints.velocity = draw(st.lists(FLOATS, max_size=5))
    odom = Odometry()
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    p.x, p.y, p.z = (draw(FLOATS) for _ in range(3))
    q.x, q.y, q.z, q.w = draw(st.just((0.0, 0.0, 0.0, 1.0)) | st.tuples(*[FLOATS] * 4))
    lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
    lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = (draw(FLOATS) for _ in range(6))
    return joints, odom


@PROPERTY
@given(state_pairs())
def test_state_messages_give_an_observation_or_a_layout_error(pair):
    joints, odom = pair
    try:
        obs = hi.msgs_to_observation(joints, odom)
    except hi.LayoutError as exc:
        assert str(exc)
        return
    assert isinstance(obs, Observation) and obs.joint_positions.shape == (3,)
    assert all(np.all(np.isfinite(v)) for v in (obs.position, obs.orientation, obs.linear_velocity,
                                                obs.angular_velocity, obs.joint_positions, obs.joint_velocities))


YAML_SCALARS = st.none() | st.booleans() | st.integers() | FLOATS | st.text(max_size=8)
PARAM_NAMES = st.sampled_from(["mode", "episodes", "k_foot", "policy", "joints", "use_sim_time", "wingspan"]) \
    | st.text(max_size=8)
YAML_VALUES = st.recursive(YAML_SCALARS, lambda inner: st.lists(inner, max_size=3)
                           | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=6)
NODE_NAMES = st.sampled_from([*hi.NODE_NAMES, "hopper_gym", ""]) | st.integers() | st.none()


@st.composite
def config_texts(draw) -> str:
    """YAML text: configs of the right shape with any content, any YAML document, or broken text."""
    kind = draw(st.sampled_from(["shaped", "shaped", "any", "text"]))
    if kind == "shaped":
        sections = draw(st.dictionaries(NODE_NAMES, st.fixed_dictionaries(
            {"ros__parameters": st.dictionaries(PARAM_NAMES, YAML_VALUES, max_size=4)}) | YAML_VALUES, max_size=3))
        return yaml.safe_dump(sections)
    if kind == "any":
        return yaml.safe_dump(draw(YAML_VALUES))
    return draw(st.sampled_from(["hopper_sim: [unclosed\n", "a: b: c\n", "!!python/object:os.system {}\n",
                                 "- &a [*a]\n", "\t\n:", "[" * 200, "hopper_sim: !!binary '%%%'\n"])
                 | st.text(max_size=60))


@PROPERTY
@given(config_texts())
def test_load_config_returns_a_checked_config_or_a_config_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("config") / "hopper.yaml"
    path.write_text(text)
    try:
        config = load_config(path)
    except ConfigError as exc:
        message = str(exc)
        assert message.startswith(str(path)) and "\n" not in message  # one line naming the file
        return
    assert isinstance(config, dict) and set(config) <= set(hi.NODE_NAMES)


def test_a_non_string_parameter_name_is_a_config_error(tmp_path):
    path = tmp_path / "hopper.yaml"
    path.write_text("hopper_sim:\n  ros__parameters:\n    0: null\n    wingspan: 3\n")
    with pytest.raises(ConfigError, match="unknown parameter"):
        load_config(path)


def _good_q_arrays(tmp_path_factory) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    states = rng.normal(size=(40, 6))
    actions = HAND_TUNED.as_array() + rng.normal(scale=[0.02, 3.0, 0.05], size=(40, 3))
    q = RBFQFunction.fit(states, actions, n_kernels=5, seed=0)
    q.settings = {"gamma": 0.9}
    path = q.save(tmp_path_factory.mktemp("q") / "good.npz")
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


ARRAYS = st.sampled_from([np.array(99), np.array("abc"), np.array([1.0, 2.0]), np.zeros((0,)), np.zeros((5, 9)),
                          np.full(9, np.nan), np.array([["x"]]), np.array(True), np.zeros((2, 2, 2)),
                          np.array(["a", "b", "c"]), np.array([1, 2, 3], dtype=np.int8)])


@pytest.fixture(scope="module")
def good_q_arrays(tmp_path_factory) -> dict[str, np.ndarray]:
    return _good_q_arrays(tmp_path_factory)


@settings(PROPERTY, report_multiple_bugs=False)
@given(st.data())
def test_a_damaged_q_function_file_gives_a_q_file_error(tmp_path_factory, good_q_arrays, data):
    """A checkpoint or initial_q_file with any one array replaced or removed: loaded, or a QFileError (which the
    scheduler reports in one line, moving a bad checkpoint aside); never another exception."""
    arrays = dict(good_q_arrays)
    for _ in range(data.draw(st.integers(1, 2))):
        key = data.draw(st.sampled_from(sorted(arrays)))
        if data.draw(st.booleans()):
            del arrays[key]
        else:
            arrays[key] = data.draw(ARRAYS)
    path = tmp_path_factory.mktemp("q") / "damaged.npz"
    np.savez(path, **arrays)
    try:
        q = RBFQFunction.load(path)
    except QFileError as exc:
        assert str(exc).startswith(str(path))
        return
    assert isinstance(q, RBFQFunction)


def test_a_pickled_object_in_a_q_function_file_is_refused_not_loaded(tmp_path, good_q_arrays):
    path = tmp_path / "pickled.npz"
    np.savez(path, **{**good_q_arrays, "weights": np.array([{"evil": 1}, None], dtype=object)})
    with pytest.raises(QFileError, match=r"not a readable \.npz file.*allow_pickle=False"):
        RBFQFunction.load(path)
