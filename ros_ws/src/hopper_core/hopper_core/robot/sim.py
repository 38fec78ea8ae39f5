"""PyBullet simulation of the hopper: rigid bodies, a real leg spring, velocity-servo hips.

Each physics step (1 kHz by default) the leg's prismatic joint gets the force of a spring-damper plus the
controller's thrust; the controller never sees or sets the spring force. The hips are velocity servos with
a torque limit (PyBullet's joint motor), which is how the report's controller commands them. All default
joint motors are switched off at load, so nothing else acts on the joints.

Determinism: every :meth:`HopperSim.reset` rebuilds the world from scratch, so the same initial condition
and the same command sequence give the same trajectory bit for bit.
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from hopper_core.robot.bullet import pybullet
from hopper_core.robot.display import display_problem
from hopper_core.robot.initial_conditions import InitialCondition
from hopper_core.robot.model import JOINT_NAMES, box_inertia, render_urdf, shipped_urdf_path
from hopper_core.robot.params import DEFAULT_PARAMS, HopperParams
from hopper_core.robot.terrain import FLAT, Terrain
from hopper_core.robot.types import (
    SAFE_COMMAND,
    JointCommand,
    Observation,
    ns_to_seconds,
    quaternion_to_matrix,
    quaternion_to_rpy,
    rpy_to_quaternion,
)

RUNTIME_PARAMS = frozenset(
    {
        "spring_stiffness", "spring_damping", "spring_preload", "thrust_limit", "hip_torque_limit",
        "hip_velocity_limit", "foot_friction", "imu_roll_bias", "imu_pitch_bias", "fall_tilt",
    }
)
"""Parameters that may change while the robot runs; they act from the next physics step on."""

ROBOT_COLOURS: dict[int, tuple[float, float, float, float]] = {
    -1: (0.95, 0.45, 0.05, 1.0),  # body: orange, far from the blue-and-white checker of the ground
    1: (0.12, 0.12, 0.14, 1.0),  # thigh (the leg housing): near black
    2: (0.85, 0.05, 0.05, 1.0),  # shin and foot: red
}
"""Link colours of the robot in :meth:`HopperSim.camera_image` (link index: RGBA); the URDF has none."""

URDF_FIELDS = frozenset(f.name for f in fields(HopperParams)) - RUNTIME_PARAMS - {"gravity", "physics_rate_hz"}
"""Parameters baked into the robot's URDF (masses, sizes, joint ranges): a change needs a new body, which
:meth:`HopperSim.use_params` arranges for the next reset. Gravity and the physics rate are set at every reset."""


@dataclass(frozen=True)
class SimSnapshot:
    """A saved state of one :class:`HopperSim` (valid until its next reset)."""

    state_id: int
    steps: int
    command: JointCommand
    push_force: tuple[float, float]
    params: HopperParams
    payload: float


class _Client:
    """PyBullet's module functions bound to one physics server (a cheaper BulletClient)."""

    def __init__(self, cid: int) -> None:
        self.cid = cid

    def __getattr__(self, name: str):
        fn = getattr(pybullet, name)

        def call(*args, **kwargs):
            return fn(*args, physicsClientId=self.cid, **kwargs)

        setattr(self, name, call)  # bind once; later lookups skip __getattr__
        return call


class HopperSim:
    """One hopper on a flat ground plane in its own PyBullet world."""

    def __init__(self, params: HopperParams = DEFAULT_PARAMS, gui: bool = False) -> None:
        params.validate()
        if gui and (problem := display_problem("the PyBullet GUI", "run without --gui")):
            raise RuntimeError(problem)  # PyBullet would kill the whole process without a word
        self._params = params
        self._cid = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        if self._cid < 0:
            raise RuntimeError("could not start PyBullet" + (" with a GUI (is there a display?)" if gui else ""))
        self._client = _Client(self._cid)
        self._tmpdir: tempfile.TemporaryDirectory[str] | None = None
        self._urdf_path = self._urdf_for(params)
        self.robot = -1
        self.ground = -1
        self._terrain = FLAT
        self.terrain_bodies: list[int] = []
        self._payload = 0.0
        self.steps = 0
        self._observed: tuple[int, Observation] | None = None  # (steps, observation) of the last read
        self._shin = JOINT_NAMES.index("leg")
        self._command = SAFE_COMMAND
        self._push_force = (0.0, 0.0)  # N, world x y, on the body's centre of mass every physics step
        self.reset(InitialCondition())

    # --- lifecycle ---
    def _urdf_for(self, params: HopperParams) -> str:
        """The shipped URDF if it describes ``params``, else one rendered into this sim's temporary folder
        (named by its content, so a body rebuilt for other parameters never reads a stale file)."""
        shipped = shipped_urdf_path()
        text = render_urdf(params)
        if shipped.exists() and shipped.read_text() == text:
            return str(shipped)
        if self._tmpdir is None:
            self._tmpdir = tempfile.TemporaryDirectory(prefix="hopper_urdf_")
        path = Path(self._tmpdir.name) / f"hopper-{hashlib.sha256(text.encode()).hexdigest()[:16]}.urdf"
        if not path.exists():
            path.write_text(text)
        return str(path)

    def close(self) -> None:
        """Disconnect from PyBullet and remove temporary files."""
        if self._client is not None:
            pybullet.disconnect(physicsClientId=self._cid)
            self._client = None
        if self._tmpdir is not None:
            self._tmpdir.cleanup()
            self._tmpdir = None

    def __enter__(self) -> HopperSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reset(self, ic: InitialCondition) -> Observation:
        """Rebuild the world and release the robot as ``ic`` says; returns the first observation."""
        c = self._client
        p = self.params
        c.resetSimulation()
        c.setPhysicsEngineParameter(fixedTimeStep=p.time_step, numSolverIterations=50, deterministicOverlappingPairs=1)
        c.setGravity(0, 0, -p.gravity)
        plane = c.createCollisionShape(pybullet.GEOM_PLANE)
        self.ground = c.createMultiBody(baseMass=0, baseCollisionShapeIndex=plane)
        self.terrain_bodies = [c.createMultiBody(baseMass=0, baseCollisionShapeIndex=c.createCollisionShape(
            pybullet.GEOM_MESH, vertices=block.vertices())) for block in self._terrain.blocks]
        orientation = rpy_to_quaternion(ic.roll, ic.pitch, ic.yaw)
        base_z = ic.drop_height + p.foot_radius + p.leg_length * math.cos(ic.roll) * math.cos(ic.pitch)
        self.robot = c.loadURDF(
            self._urdf_path, [0, 0, base_z], orientation.tolist(), flags=pybullet.URDF_USE_INERTIA_FROM_FILE
        )
        names = tuple(c.getJointInfo(self.robot, j)[1].decode() for j in range(c.getNumJoints(self.robot)))
        if names != JOINT_NAMES:
            raise RuntimeError(f"URDF joints {names} differ from {JOINT_NAMES}")
        joints = list(range(len(JOINT_NAMES)))
        c.setJointMotorControlArray(self.robot, joints, pybullet.VELOCITY_CONTROL, forces=[0.0] * len(joints))
        for link in [-1, *joints]:
            c.changeDynamics(self.robot, link, linearDamping=0.0, angularDamping=0.0, maxJointVelocity=100.0)
        self._apply_friction()
        c.resetBaseVelocity(self.robot, [ic.vx, ic.vy, 0.0], [0.0, 0.0, 0.0])
        self.steps = 0
        self._observed = None
        self._command = SAFE_COMMAND
        self._push_force = (0.0, 0.0)
        self._payload = 0.0
        self._apply_hip_command()
        return self.observe()

    # --- parameters ---
    @property
    def params(self) -> HopperParams:
        """The robot simulated now (change it with :meth:`use_params` or :meth:`set_params`)."""
        return self._params

    def use_params(self, params: HopperParams) -> None:
        """Simulate ``params`` from the next :meth:`reset` on, whatever changed: a change of a URDF field
        (:data:`URDF_FIELDS`) loads a body rendered for it, the rest is read at every reset and step."""
        params.validate()
        if any(getattr(params, name) != getattr(self._params, name) for name in URDF_FIELDS):
            self._urdf_path = self._urdf_for(params)
        self._params = params

    def set_params(self, **changes: float) -> HopperParams:
        """Change runtime parameters (see :data:`RUNTIME_PARAMS`); they act from the next physics step."""
        not_runtime = set(changes) - RUNTIME_PARAMS
        if not_runtime:
            raise ValueError(
                f"parameter(s) {', '.join(sorted(not_runtime))} cannot change while running; "
                f"runtime parameters are {', '.join(sorted(RUNTIME_PARAMS))}"
            )
        self._params = self._params.with_changes(**changes)
        self._apply_friction()
        self._apply_hip_command()
        return self.params

    def use_terrain(self, terrain: Terrain) -> None:
        """Build ``terrain`` on the ground from the next :meth:`reset` on."""
        self._terrain = terrain

    @property
    def terrain(self) -> Terrain:
        return self._terrain

    def _apply_friction(self) -> None:
        """The foot's friction with the ground is ``foot_friction`` (a patch: its own): Bullet multiplies the two
        bodies' coefficients, so the foot's is 1 and the ground carries the value."""
        c, f = self._client, self.params.foot_friction
        c.changeDynamics(self.robot, self._shin, lateralFriction=1.0, restitution=0.0)
        c.changeDynamics(self.ground, -1, lateralFriction=f, restitution=0.0)
        for body, block in zip(self.terrain_bodies, self._terrain.blocks, strict=True):
            # soft ground: a spring of this stiffness, damped about critically for the 10 kg body on it
            soft = {} if block.stiffness is None else {"contactStiffness": block.stiffness,
                                                        "contactDamping": 2 * math.sqrt(block.stiffness * 10.0)}
            c.changeDynamics(body, -1, lateralFriction=f if block.friction is None else block.friction,
                             restitution=0.0, **soft)

    def set_payload(self, kg: float) -> None:
        """Carry ``kg`` more on the body from now on (spread like the body, so its inertia grows in proportion);
        a reset takes it off."""
        p = self.params
        mass = p.body_mass + kg
        if mass <= 0:
            raise ValueError(f"the body's mass with the payload must be > 0 kg, got {mass!r}")
        inertia = list(box_inertia(mass, *p.body_size))
        self._client.changeDynamics(self.robot, -1, mass=mass, localInertiaDiagonal=inertia)
        self._payload = kg

    @property
    def payload(self) -> float:
        return self._payload

    # --- stepping ---
    def command(self, cmd: JointCommand) -> JointCommand:
        """Set the actuator command held from now on, clipped to the actuator limits; returns what is applied.

        A non-finite command is replaced by :data:`~hopper_core.robot.types.SAFE_COMMAND`.
        """
        values = cmd.as_array()
        if not np.all(np.isfinite(values)):
            cmd = SAFE_COMMAND
        v = self.params.hip_velocity_limit
        self._command = JointCommand(
            hip_roll_velocity=min(v, max(-v, cmd.hip_roll_velocity)),
            hip_pitch_velocity=min(v, max(-v, cmd.hip_pitch_velocity)),
            leg_thrust=min(self.params.thrust_limit, max(0.0, cmd.leg_thrust)),
        )
        self._apply_hip_command()
        return self._command

    def _apply_hip_command(self) -> None:
        tau = self.params.hip_torque_limit
        self._client.setJointMotorControlArray(
            self.robot,
            [0, 1],
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[self._command.hip_roll_velocity, self._command.hip_pitch_velocity],
            forces=[tau, tau],
        )

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps, applying spring, damper and thrust on the leg (and a push force on the
        body, if one is held) before each."""
        p = self.params
        robot, shin, cid = self.robot, self._shin, self._cid
        k, b, preload = p.spring_stiffness, p.spring_damping, p.spring_preload
        extend = preload + self._command.leg_thrust
        get_state, set_motor, step = pybullet.getJointState, pybullet.setJointMotorControl2, pybullet.stepSimulation
        torque = pybullet.TORQUE_CONTROL
        fx, fy = self._push_force
        for _ in range(n):
            q, qd = get_state(robot, shin, physicsClientId=cid)[:2]
            set_motor(robot, shin, torque, force=-(k * q + b * qd + extend), physicsClientId=cid)
            if fx or fy:  # external forces last one step in PyBullet: applied again before each
                centre = pybullet.getBasePositionAndOrientation(robot, physicsClientId=cid)[0]
                pybullet.applyExternalForce(robot, -1, [fx, fy, 0.0], centre, pybullet.WORLD_FRAME,
                                            physicsClientId=cid)
            step(physicsClientId=cid)
        self.steps += n
        self._observed = None

    # --- snapshots (for lookahead: try a choice, come back) ---
    def snapshot(self) -> SimSnapshot:
        """The whole simulated state now (PyBullet's in-memory state and this object's own); see :meth:`restore`."""
        return SimSnapshot(self._client.saveState(), self.steps, self._command, self._push_force, self._params,
                           self._payload)

    def restore(self, snapshot: SimSnapshot) -> None:
        """Back to a snapshot of this world (taken since the last reset): what follows is bit for bit what
        followed the snapshot the first time, given the same commands."""
        self._client.restoreState(snapshot.state_id)
        self.steps, self._command, self._push_force = snapshot.steps, snapshot.command, snapshot.push_force
        if snapshot.payload != self._payload:
            self.set_payload(snapshot.payload)
        if snapshot.params != self._params:
            self._params = snapshot.params
            self._apply_friction()
        self._observed = None
        self._apply_hip_command()

    def forget(self, snapshot: SimSnapshot) -> None:
        """Free a snapshot's memory in PyBullet."""
        self._client.removeState(snapshot.state_id)

    # --- pushes ---
    def push_velocity(self, dvx: float, dvy: float) -> None:
        """Change the robot's horizontal velocity by (dvx, dvy) m/s in the world frame, now (a sharp kick: the
        base moves, the joints keep their rates, so every link gets the same change)."""
        lin, ang = self._client.getBaseVelocity(self.robot)
        self._client.resetBaseVelocity(self.robot, [lin[0] + dvx, lin[1] + dvy, lin[2]], list(ang))
        self._observed = None

    def hold_push_force(self, fx: float, fy: float) -> None:
        """Apply a horizontal force (N, world x y) on the body's centre of mass in every physics step from now
        until it is changed (0, 0 ends it; a reset ends it too)."""
        self._push_force = (float(fx), float(fy))

    @property
    def time_ns(self) -> int:
        """Simulated time since reset, integer nanoseconds (the exact clock; ROS stamps carry it unchanged)."""
        return self.steps * self.params.step_ns

    @property
    def time(self) -> float:
        """Simulated time since reset, s (always ``time_ns * 1e-9``, so every node computes the same float)."""
        return ns_to_seconds(self.time_ns)

    # --- sensing ---
    def true_observation(self) -> Observation:
        """The robot's exact state (read once per physics step: a second call before the next step, as an
        episode makes at each reward step, returns the same object)."""
        if self._observed is not None and self._observed[0] == self.steps:
            return self._observed[1]
        c = self._client
        pos, orn = c.getBasePositionAndOrientation(self.robot)
        lin, ang = c.getBaseVelocity(self.robot)
        states = c.getJointStates(self.robot, [0, 1, 2])
        to_body = quaternion_to_matrix(np.array(orn)).T
        obs = Observation(
            time=self.time,
            position=np.array(pos),
            orientation=np.array(orn),
            linear_velocity=to_body @ np.array(lin),
            angular_velocity=to_body @ np.array(ang),
            joint_positions=np.array([s[0] for s in states]),
            joint_velocities=np.array([s[1] for s in states]),
        )
        self._observed = (self.steps, obs)
        return obs

    def observe(self, true: Observation | None = None) -> Observation:
        """What the sensors report: the true state (read now unless given) with the IMU attitude bias added."""
        obs = true if true is not None else self.true_observation()
        p = self.params
        if p.imu_roll_bias == 0.0 and p.imu_pitch_bias == 0.0:
            return obs
        roll, pitch, yaw = quaternion_to_rpy(obs.orientation)
        biased = rpy_to_quaternion(roll + p.imu_roll_bias, pitch + p.imu_pitch_bias, yaw)
        return Observation(
            obs.time, obs.position, biased, obs.linear_velocity, obs.angular_velocity,
            obs.joint_positions, obs.joint_velocities,
        )

    def centre_of_mass_velocity(self) -> np.ndarray:
        """Velocity of the whole robot's centre of mass in the world frame, m/s (3,): what a push changes by
        exactly impulse / total mass while the foot is off the ground."""
        c = self._client
        momentum = c.getDynamicsInfo(self.robot, -1)[0] * np.array(c.getBaseVelocity(self.robot)[0])
        mass = c.getDynamicsInfo(self.robot, -1)[0]
        for link in range(len(JOINT_NAMES)):
            link_mass = c.getDynamicsInfo(self.robot, link)[0]
            momentum += link_mass * np.array(c.getLinkState(self.robot, link, computeLinkVelocity=1)[6])
            mass += link_mass
        return momentum / mass

    def body_touches_ground(self) -> bool:
        """True if any link but the foot is in contact with the ground or the terrain."""
        return any(cp[3] != self._shin for body in (self.ground, *self.terrain_bodies)
                   for cp in self._client.getContactPoints(bodyA=self.robot, bodyB=body))

    def fallen(self, obs: Observation | None = None) -> bool:
        """The fall test: the body (or any link but the foot) touches the ground, or tilts past ``fall_tilt``.

        A non-finite state (the physics blew up) counts as a fall too, so the episode ends instead of going
        on with a state that every comparison calls upright and that a controller must refuse."""
        obs = obs if obs is not None else self.true_observation()
        finite = np.isfinite(np.concatenate((obs.position, obs.orientation, obs.linear_velocity,
                                             obs.angular_velocity, obs.joint_positions))).all()
        return not finite or obs.tilt > self.params.fall_tilt or self.body_touches_ground()

    def foot_contact(self) -> bool:
        """True if the foot touches the ground (ground truth, for tests; the controller infers contact)."""
        return any(self._client.getContactPoints(bodyA=self.robot, bodyB=body, linkIndexA=self._shin)
                   for body in (self.ground, *self.terrain_bodies))

    # --- pictures ---
    def camera_image(self, width: int, height: int, target: Sequence[float], distance: float, yaw: float,
                     pitch: float, fov: float = 50.0,
                     colours: Mapping[int, Sequence[float]] = ROBOT_COLOURS) -> np.ndarray:
        """An RGB picture (height, width, 3) uint8 from a camera orbiting ``target`` (m) at ``distance`` (m),
        ``yaw`` and ``pitch`` in degrees (PyBullet's convention: pitch < 0 looks down).

        Uses PyBullet's CPU TinyRenderer, which works headless in DIRECT mode (no display, no GPU). The robot's
        links are painted with ``colours`` first (every call: a reset rebuilds the world and its colours); this
        changes nothing in the physics. The ground plane renders with PyBullet's blue-and-white checker.
        """
        c = self._client
        for link, rgba in colours.items():
            c.changeVisualShape(self.robot, link, rgbaColor=list(rgba))
        view = c.computeViewMatrixFromYawPitchRoll(list(target), distance, yaw, pitch, 0.0, 2)
        projection = c.computeProjectionMatrixFOV(fov, width / height, 0.05, 100.0)
        # no shadows: TinyRenderer's shadow map draws acne rings over the ground and hardly a shadow
        _, _, rgba_pixels, _, _ = c.getCameraImage(width, height, view, projection, shadow=0,
                                                   renderer=pybullet.ER_TINY_RENDERER)
        return np.asarray(rgba_pixels, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()
