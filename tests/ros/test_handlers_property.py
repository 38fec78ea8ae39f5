"""Property tests (hypothesis) over the pure parts of the nodes' message and config handlers.

Whatever arrives on a topic or in a config file, these functions either return a value or raise the documented
error (ValueError, of which LayoutError and ConfigError are subclasses); a node catches exactly that and warns,
so no input can make a node raise. What they accept they return exactly as it was carried: valid messages and
configs (built field by field here, not with the writers under test) are accepted with their values, and the
writers produce exactly that layout. Deterministic (derandomize) and fast.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from hopper_bringup.config import ConfigError, known_parameters, load_config
from hopper_core.control.gains import GAIN_NAMES, GAIN_RANGES, HAND_TUNED, Gains
from hopper_core.control.schedule import UNTAGGED
from hopper_core.learning.qfunction import QFileError, RBFQFunction
from hopper_core.robot.model import JOINT_NAMES
from hopper_core.robot.types import JointCommand, Observation
from hopper_core.task.lookahead import AHEAD_NAMES
from hopper_ros import interfaces as hi

PROPERTY = settings(derandomize=True, max_examples=150, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([0.0, -0.0, 1.0, 0.08, 30.0, 0.1, 1e300])
KNOWN_LABELS = (*GAIN_NAMES, *JOINT_NAMES, *hi.BOUND_FIELDS, "stamp", "", "K_FOOT", "k_foot ")
LABELS = st.sampled_from(KNOWN_LABELS) | st.text(max_size=12)
FINITE = st.floats(allow_nan=False, allow_infinity=False)
STAMPS = st.integers(0, 2**53) | st.sampled_from([0, 5_000_000, 10**9])  # whole ns, exact in a float64


def vector(labels, data, offset: int) -> Float64MultiArray:
    """A labelled vector built field by field as docs/interfaces.md describes it (not with the code under test)."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=1, stride=1) for label in labels]
    msg.layout.data_offset = offset
    msg.data = [float(v) for v in data]
    return msg


def layout(msg: Float64MultiArray) -> tuple:
    """Everything a labelled vector carries, comparable with ==."""
    return ([(d.label, d.size, d.stride) for d in msg.layout.dim], msg.layout.data_offset, list(msg.data))


def readable(msg: Float64MultiArray, labels, stamped: bool | None) -> bool:
    """Whether docs/interfaces.md says a reader expecting ``labels`` accepts ``msg``: same labels, offset 0 or 1
    (as ``stamped`` asks), one value per label after it, all finite, a stamp of whole non-negative ns."""
    offset, data = msg.layout.data_offset, list(msg.data)
    return ([d.label for d in msg.layout.dim] == list(labels)
            and offset in ((0, 1) if stamped is None else (1,) if stamped else (0,))
            and len(data) == offset + len(labels) and all(math.isfinite(v) for v in data)
            and (offset == 0 or (data[0] >= 0 and data[0] == math.floor(data[0]))))


def in_range(values) -> bool:
    return all(GAIN_RANGES[g][0] <= v <= GAIN_RANGES[g][1] for g, v in zip(GAIN_NAMES, values, strict=True))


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
    valid = readable(msg, GAIN_NAMES, None) and in_range(list(msg.data)[msg.layout.data_offset:])
    try:
        gains, tag = hi.msg_to_gains(msg)
    except ValueError as exc:  # LayoutError is one
        assert str(exc)  # the warning names the problem
        assert not valid, f"a valid gains message was refused: {exc}"
        return
    assert valid, f"an invalid gains message was accepted: {layout(msg)}"
    offset, data = msg.layout.data_offset, list(msg.data)
    assert gains.as_array().tolist() == data[offset:]  # exactly the values carried
    assert tag == (int(data[0]) if offset else UNTAGGED)
    assert hi.msg_to_gains(hi.gains_to_msg(gains, tag)) == (gains, tag)  # what was accepted round-trips


@PROPERTY
@given(*(st.floats(*GAIN_RANGES[g]) for g in GAIN_NAMES), st.just(UNTAGGED) | STAMPS)
def test_valid_gains_messages_are_accepted_with_their_values_and_tag(k_foot, kp_att, kd_att, tag):
    stamp = [] if tag == UNTAGGED else [tag]
    msg = vector(GAIN_NAMES, [*stamp, k_foot, kp_att, kd_att], len(stamp))
    assert hi.msg_to_gains(msg) == (Gains(k_foot, kp_att, kd_att), tag)
    assert layout(hi.gains_to_msg(Gains(k_foot, kp_att, kd_att), tag)) == layout(msg)  # the writer's layout


@PROPERTY
@given(labelled_vectors(near=JOINT_NAMES), st.permutations(JOINT_NAMES))
def test_command_messages_give_finite_commands_or_a_layout_error(msg, joints):
    for order in (JOINT_NAMES, tuple(joints)):
        valid = readable(msg, order, True)
        try:
            stamp, command = hi.msg_to_command(msg, order)
        except hi.LayoutError as exc:
            assert str(exc)
            assert not valid, f"a valid command was refused: {exc}"
        except ValueError as exc:  # JointCommand's own check (cannot happen after the layout check)
            pytest.fail(f"msg_to_command raised a plain ValueError, not a LayoutError: {exc}")
        else:
            assert valid, f"an invalid command was accepted: {layout(msg)}"
            data = list(msg.data)
            by_joint = dict(zip(order, data[1:], strict=True))
            assert stamp == int(data[0])
            assert command.as_array().tolist() == [by_joint[j] for j in JOINT_NAMES]
        # the sim's fallback: the stamp of a rejected command, if readable (never raises)
        fallback = hi.command_stamp(msg)
        assert fallback is None or (isinstance(fallback, int) and fallback >= 0)


@PROPERTY
@given(STAMPS, st.lists(FINITE, min_size=3, max_size=3), st.permutations(JOINT_NAMES),
       st.sampled_from([math.nan, math.inf, -math.inf]), st.integers(0, 2))
def test_valid_commands_are_accepted_with_their_stamp_and_values(stamp, values, order, bad, which):
    """A command in any joint order (the ``joints`` parameter) is read back joint by joint; one with a non-finite
    value is refused, but the sim still reads its stamp (to apply the safe command to that very tick)."""
    by_joint = dict(zip(JOINT_NAMES, values, strict=True))
    msg = vector(order, [stamp, *(by_joint[j] for j in order)], 1)
    expected = JointCommand(hip_roll_velocity=by_joint["hip_roll"], hip_pitch_velocity=by_joint["hip_pitch"],
                            leg_thrust=by_joint["leg"])
    assert hi.msg_to_command(msg, order) == (stamp, expected)
    assert layout(hi.command_to_msg(expected, stamp, order)) == layout(msg)
    assert hi.command_stamp(msg) == stamp
    msg.data[1 + which] = bad
    with pytest.raises(hi.LayoutError, match="non-finite"):
        hi.msg_to_command(msg, order)
    assert hi.command_stamp(msg) == stamp


@PROPERTY
@given(labelled_vectors(near=hi.BOUND_FIELDS))
def test_bound_messages_parse_or_raise_a_value_error(msg):
    valid = readable(msg, hi.BOUND_FIELDS, False) and in_range(list(msg.data)[11:14])
    try:
        bound = hi.BoundMessage.from_msg(msg)
    except ValueError as exc:
        assert str(exc)
        assert not valid, f"a valid bound message was refused: {exc}"
        return
    assert valid, f"an invalid bound message was accepted: {layout(msg)}"
    assert bound.state.tolist() == list(msg.data)[3:9] and bound.gains.as_array().tolist() == list(msg.data)[11:14]
    again = hi.BoundMessage.from_msg(bound.to_msg())
    assert list(again.to_msg().data) == list(bound.to_msg().data)  # what was accepted round-trips


@PROPERTY
@given(st.integers(0, 2**31), st.integers(0, 10**6), STAMPS, st.lists(FINITE, min_size=6, max_size=6), FINITE,
       st.integers(0, 10**6), *(st.floats(*GAIN_RANGES[g]) for g in GAIN_NAMES), st.booleans(), st.booleans(),
       st.tuples(FINITE, FINITE), st.tuples(*[FINITE] * len(AHEAD_NAMES)))
def test_valid_bound_messages_round_trip_with_their_values(episode, bound, time_ns, state, reward, steps, k_foot,
                                                           kp_att, kd_att, fallen, done, command, ahead):
    data = [episode, bound, time_ns, *state, reward, steps, k_foot, kp_att, kd_att, float(fallen), float(done),
            *command, *ahead]
    msg = vector(hi.BOUND_FIELDS, data, 0)
    got = hi.BoundMessage.from_msg(msg)
    assert (got.episode, got.bound, got.time_ns, got.reward, got.steps, got.fallen, got.done, got.command,
            got.ahead) == (episode, bound, time_ns, reward, steps, fallen, done, command, ahead)
    assert got.state.tolist() == state and got.gains == Gains(k_foot, kp_att, kd_att)
    assert layout(got.to_msg()) == layout(msg)  # and the writer gives the same message back


@PROPERTY
@given(labelled_vectors(), st.lists(LABELS, max_size=5), st.sampled_from([None, True, False]))
def test_read_labelled_vector_returns_finite_named_values_or_a_layout_error(msg, labels, stamped):
    for expected in (labels, [d.label for d in msg.layout.dim]):
        valid = readable(msg, expected, stamped)
        try:
            stamp, values = hi.read_labelled_vector(msg, expected, stamped)
        except hi.LayoutError as exc:
            assert str(exc)
            assert not valid, f"a valid labelled vector was refused: {exc}"
            continue
        assert valid, f"an invalid labelled vector was accepted: {layout(msg)}"
        offset = msg.layout.data_offset
        assert values.tolist() == list(msg.data)[offset:]
        assert stamp == (int(msg.data[0]) if offset else None)


@PROPERTY
@given(st.lists(LABELS, max_size=6).flatmap(lambda labels: st.tuples(
    st.just(labels), st.lists(FINITE, min_size=len(labels), max_size=len(labels)))),
    st.none() | STAMPS, st.booleans())
def test_valid_labelled_vectors_give_their_stamp_and_values(labels_values, stamp, either):
    labels, values = labels_values
    msg = vector(labels, ([] if stamp is None else [stamp]) + values, 0 if stamp is None else 1)
    got_stamp, got = hi.read_labelled_vector(msg, labels, None if either else stamp is not None)
    assert got_stamp == stamp and got.tolist() == values
    assert layout(hi.labelled_vector(labels, values, stamp)) == layout(msg)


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


def carried(joints: JointState, odom: Odometry) -> dict[str, list[float]]:
    """The observation fields a /joint_states + /hopper/odom pair carries (docs/interfaces.md)."""
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
    return {"position": [p.x, p.y, p.z], "orientation": [q.x, q.y, q.z, q.w],
            "linear_velocity": [lin.x, lin.y, lin.z], "angular_velocity": [ang.x, ang.y, ang.z],
            "joint_positions": list(joints.position), "joint_velocities": list(joints.velocity)}


def check_observation(obs: Observation, joints: JointState, odom: Odometry) -> None:
    assert obs.time == hi.ns_of(joints.header.stamp) * 1e-9
    for name, values in carried(joints, odom).items():
        assert getattr(obs, name).tolist() == values, name


@PROPERTY
@given(state_pairs())
def test_state_messages_give_an_observation_or_a_layout_error(pair):
    joints, odom = pair
    fields = carried(joints, odom)
    valid = (list(joints.name) == list(JOINT_NAMES) and len(joints.position) == len(joints.velocity) == 3
             and all(math.isfinite(v) for values in fields.values() for v in values)
             and abs(math.hypot(*fields["orientation"]) - 1.0) <= 1e-3)
    try:
        obs = hi.msgs_to_observation(joints, odom)
    except hi.LayoutError as exc:
        assert str(exc)
        assert not valid, f"a valid state was refused: {exc}"
        return
    assert valid, f"an invalid state was accepted: {fields}"
    check_observation(obs, joints, odom)


@st.composite
def valid_states(draw) -> tuple[int, JointState, Odometry]:
    """A /joint_states + /hopper/odom pair of one tick, built field by field: any finite values, a unit quaternion."""
    ns = draw(STAMPS)
    joints = JointState()
    joints.header.stamp.sec, joints.header.stamp.nanosec = divmod(ns, 10**9)
    joints.name = list(JOINT_NAMES)
    joints.position = draw(st.lists(FINITE, min_size=3, max_size=3))
    joints.velocity = draw(st.lists(FINITE, min_size=3, max_size=3))
    odom = Odometry()
    odom.header.stamp = joints.header.stamp
    odom.header.frame_id, odom.child_frame_id = hi.ODOM_FRAME, hi.BASE_FRAME
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    p.x, p.y, p.z = draw(st.lists(FINITE, min_size=3, max_size=3))
    quaternion = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
        lambda v: math.hypot(*v) > 0.5)))
    q.x, q.y, q.z, q.w = (float(v) for v in quaternion / np.linalg.norm(quaternion))
    lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
    lin.x, lin.y, lin.z, ang.x, ang.y, ang.z = draw(st.lists(FINITE, min_size=6, max_size=6))
    return ns, joints, odom


@PROPERTY
@given(valid_states())
def test_valid_state_messages_give_the_observation_they_carry(state):
    ns, joints, odom = state
    obs = hi.msgs_to_observation(joints, odom)
    check_observation(obs, joints, odom)
    assert obs.time == ns * 1e-9
    assert hi.observation_to_msgs(obs, ns) == (joints, odom)  # and the sim's writer sends exactly these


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
@example("hopper_sim:\n  ros__parameters:\n    ? '\n\n      '\n    : null\n")  # a parameter named by a line break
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
    sections = yaml.safe_load(text)  # accepted: node -> its ros__parameters, as written, every name declared
    assert yaml.safe_dump(config) == yaml.safe_dump({node: s["ros__parameters"] for node, s in sections.items()})
    assert all(set(params) <= known_parameters(node) for node, params in config.items())


VALID_YAML_VALUES = st.none() | st.booleans() | st.integers() | FINITE | st.text(max_size=8) \
    | st.lists(FINITE, max_size=3) | st.lists(st.text(max_size=5), max_size=3)


@st.composite
def valid_configs(draw) -> dict[str, dict]:
    """Configs of some of the three nodes, each setting some of the parameters that node declares."""
    nodes = draw(st.lists(st.sampled_from(hi.NODE_NAMES), unique=True, max_size=3))
    return {node: {"ros__parameters": draw(st.dictionaries(st.sampled_from(sorted(known_parameters(node))),
                                                           VALID_YAML_VALUES, max_size=5))} for node in nodes}


@PROPERTY
@given(valid_configs())
def test_valid_configs_are_loaded_with_every_parameter_as_written(tmp_path_factory, sections):
    path = tmp_path_factory.mktemp("config") / "hopper.yaml"
    path.write_text(yaml.safe_dump(sections))
    assert load_config(path) == {node: section["ros__parameters"] for node, section in sections.items()}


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
    q.weights = rng.normal(size=q.weights.shape)  # learned values, not the zeros of a fresh fit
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
    for name in ("mean", "scale", "centres", "weights", "candidates"):  # loaded: what the file holds
        assert np.array_equal(getattr(q, name), arrays[name]), name


def test_the_undamaged_q_function_file_loads_with_its_values(tmp_path, good_q_arrays):
    """The file the damaged ones are made from is itself accepted (else every damage above would be refused)."""
    path = tmp_path / "good.npz"
    np.savez(path, **good_q_arrays)
    q = RBFQFunction.load(path)
    for name in ("mean", "scale", "centres", "weights", "candidates"):
        assert np.array_equal(getattr(q, name), good_q_arrays[name]), name
    assert q.sigma2 == float(good_q_arrays["sigma2"]) and q.settings == {"gamma": "0.9"}


def test_a_pickled_object_in_a_q_function_file_is_refused_not_loaded(tmp_path, good_q_arrays):
    path = tmp_path / "pickled.npz"
    np.savez(path, **{**good_q_arrays, "weights": np.array([{"evil": 1}, None], dtype=object)})
    with pytest.raises(QFileError, match=r"not a readable \.npz file.*allow_pickle=False"):
        RBFQFunction.load(path)
