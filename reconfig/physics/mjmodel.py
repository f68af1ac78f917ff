"""One MuJoCo model of the walking arm and the structure, built with ``mujoco.MjSpec``.

The same compiled model serves C MuJoCo and MJX; what differs between trajectories is data:

- the world frame of the model is the base frame of the current foothold (DESIGN "The assembly
  arm"): the arm is rooted there, J1 roll about base z, L1 = 1.0, J2..J4 pitch about y,
  L2 = L3 = 1.5, L4 = 1.0, J5 roll, the ``tool`` site at the tool interface centre (z out of
  the tool). MJX applies mocap poses after the kinematic tree, so a mocap body cannot carry
  the arm; instead the structure is placed relative to the foothold (without gravity the
  physics is the same in any frame);
- ``n_slots`` structure modules are mocap unit boxes (position and orientation in the base
  frame); a slot not in use is parked far away;
- the carried module is a free ``payload`` body whose frame is the grasped face's centre (the
  box centre 0.5 along its z), welded to the tool frame with no offset while the weld equality
  is active (zero anchors, so C MuJoCo and MJX read the weld alike).

Each joint has a position servo (``kp``) and a velocity servo (``kv``, driven by the reference
velocity) whose sum is clamped by the joint's torque limit (``actfrcrange``). Gravity is zero.

Collisions are probed with envelope geoms: the links L1..L4, the tool plate and the payload
carry a copy inflated by ``ENVELOPE`` (L1's starts ``L1_PROBE_START`` along L1, above the
foothold's face; the payload's is a grown box); envelopes collide with structure boxes only
(contype/conaffinity) and their contacts are probes (impedance 1e-4, direct stiffness 1e-6:
forces near 1e-5 N), so a colliding path is measured as commanded. A contact sensor per
envelope reports its deepest contact: clearance is ``ENVELOPE + dist`` and the true geometry
penetrates by ``-(ENVELOPE + dist)`` when positive. MJX reports no distance for separated boxes;
the inflation gives clearances below ENVELOPE. The tool plate (a disc, which no grown primitive
bounds tightly) is probed by an exact copy with a contact margin of ``ENVELOPE`` instead
(``tool_probe``: its distance is the true one), on C MuJoCo only: MJX has no cylinder-box
collision (``for_mjx``).

Self-collision: the links' own capsules, the tool plate and the payload's own box form a
second collision class that meets only itself (probe contacts too), except the allowed
pairs ``ALLOWED_SELF_PAIRS`` (neighbours in the chain, and the tool and L4 against the module the
tool holds, which they touch by design). A contact sensor per such geom reports its deepest
contact: the parts penetrate each other by ``-dist``.
"""

from __future__ import annotations

import copy
import dataclasses
import functools

import mujoco
import numpy as np

from reconfig.arm.constants import ARM_RADIUS, PLATE_HALF, PLATE_RADIUS, SELF_COLLIDING
from reconfig.arm.kinematics import JOINT_LIMITS, LINKS

JOINT_NAMES = ("j1", "j2", "j3", "j4", "j5")
#: Bodies of the chain, base to tool; joint ``JOINT_NAMES[k]`` sits at the origin of body k+1.
ARM_BODIES = ("base", "link1", "link2", "link3", "link4", "tool")
#: Inflation of the collision envelopes: clearances below it are measured.
ENVELOPE = 0.1
#: Arm links whose envelopes (capsules) are probed against the structure, in sensor order.
PROBED_LINKS = ("link2", "link3", "link4")
#: L1's envelope starts this far along L1 (its cap this far less the envelope radius above
#: the foothold's face, which the base stands on).
L1_PROBE_START = 0.35
#: Bodies whose self geoms are probed against each other (sensor order); the payload is the
#: held module of ``SELF_COLLIDING``.
SELF_BODIES = ("link1", "link2", "link3", "link4", "tool", "payload")
_COLLIDING = {frozenset("payload" if part == "module" else part for part in pair) for pair in SELF_COLLIDING}
#: Body pairs that may touch, excluded from collisions: the pairs of ``SELF_BODIES`` that
#: ``reconfig.arm.constants.SELF_COLLIDING`` leaves out (chain neighbours, the plate and L4
#: against the held module).
ALLOWED_SELF_PAIRS = tuple(
    (a, b) for i, a in enumerate(SELF_BODIES) for b in SELF_BODIES[i + 1:] if frozenset((a, b)) not in _COLLIDING
)
LINK_MASS = 5.0
MODULE_MASS = 10.0
#: Rotor inertia reflected through the joint gear (kg m^2), the same on every joint.
ARMATURE = 10.0
KP = 2.0e4
KV = 2.0e3
#: Joint torque limits (N m), J1..J5.
TORQUE_LIMITS = np.array([400.0, 400.0, 400.0, 400.0, 200.0])
TIMESTEP = 0.01
SOLVER_ITERATIONS = 2
LS_ITERATIONS = 4
#: MJX broad phase: closest geom pairs kept per collision function, contacts kept per condim.
MAX_GEOM_PAIRS = 8
MAX_CONTACT_POINTS = 16
#: Where unused structure slots and the idle payload wait: far from any lattice cell.
PARK_DISTANCE = 1000.0
#: Probe contacts: least impedance and direct zero-ish stiffness and damping (forces ~1e-5 N).
_SOFT_SOLIMP = (1e-4, 1e-4, 0.001, 0.5, 2.0)
_SOFT_SOLREF = (-1e-6, -1e-6)

#: Colours of module types (RGBA); other types get a colour from ``type_colour``'s hash.
TYPE_COLOURS = {
    "core": (0.85, 0.75, 0.2, 1.0),
    "camera": (0.2, 0.45, 0.85, 1.0),
    "thruster": (0.85, 0.3, 0.2, 1.0),
    "antenna": (0.7, 0.7, 0.75, 1.0),
    "battery": (0.3, 0.7, 0.3, 1.0),
    "solar": (0.15, 0.2, 0.5, 1.0),
    "structure": (0.55, 0.55, 0.55, 1.0),
}
_ARM_RGBA = (0.9, 0.9, 0.92, 1.0)
_ENVELOPE_RGBA = (1.0, 0.3, 0.3, 0.15)
VISUAL_GROUP, ENVELOPE_GROUP = 0, 3


def type_colour(name: str) -> tuple[float, float, float, float]:
    """RGBA of a module type: ``TYPE_COLOURS`` or a stable colour derived from the name."""
    if name in TYPE_COLOURS:
        return TYPE_COLOURS[name]
    h = sum((i + 1) * ord(c) for i, c in enumerate(name))
    return (0.3 + 0.6 * (h % 7) / 6, 0.3 + 0.6 * (h % 5) / 4, 0.3 + 0.6 * (h % 3) / 2, 1.0)


def _capsule(body, name: str, length: float, inflate: float, *, group: int, rgba, probe: bool, mass: float,
             start: float = 0.0, self_class: bool = False):
    """A link capsule along body z whose ``ARM_RADIUS`` core spans ``start``..``length``,
    inflated by ``inflate``."""
    geom = body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, 0, start + ARM_RADIUS, 0, 0, length - ARM_RADIUS],
        size=[ARM_RADIUS + inflate, 0, 0],
        group=group,
        rgba=rgba,
        mass=mass,
    )
    _collision_role(geom, probe, self_class)
    return geom


#: Collision classes (contype/conaffinity bits): envelopes meet structure boxes, self geoms meet
#: self geoms, nothing else meets anything.
_PROBE_BIT, _SELF_BIT = 1, 2


def _collision_role(geom, probe: bool, self_class: bool = False) -> None:
    """Envelopes collide with structure boxes only, self geoms with self geoms (softly); other
    geoms with nothing."""
    geom.contype = (_PROBE_BIT if probe else 0) | (_SELF_BIT if self_class else 0)
    geom.conaffinity = _SELF_BIT if self_class else 0
    geom.condim = 1
    if probe or self_class:
        _soften(geom)


def _soften(geom) -> None:
    geom.solimp = _SOFT_SOLIMP
    geom.solref = _SOFT_SOLREF


def add_arm(spec: mujoco.MjSpec):
    """Add the arm to ``spec``: ``base`` body at the origin, five hinged links, ``tool`` body and site.

    The chain follows DESIGN exactly; visual capsules are ``ARM_RADIUS`` thick and carry the
    link mass. Returns the tool body.
    """
    base = spec.worldbody.add_body(name="base")
    base.add_geom(
        name="base_plate", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.3, 0.02, 0],
        pos=[0, 0, 0.02], rgba=_ARM_RGBA, group=VISUAL_GROUP, mass=1.0,
    )
    _collision_role(base.geoms[0], probe=False)
    parent = base
    offsets = (0.0, *LINKS[:3])
    axes = ((0, 0, 1), (0, 1, 0), (0, 1, 0), (0, 1, 0))
    for k, (offset, axis) in enumerate(zip(offsets, axes)):
        body = parent.add_body(name=ARM_BODIES[k + 1], pos=[0, 0, offset])
        _add_joint(body, k, axis)
        name = ARM_BODIES[k + 1]
        _capsule(body, f"{name}_visual", LINKS[k], 0.0, group=VISUAL_GROUP, rgba=_ARM_RGBA, probe=False,
                 mass=LINK_MASS, self_class=True)
        start = L1_PROBE_START - ARM_RADIUS if name == "link1" else 0.0
        _capsule(
            body, f"{name}_envelope", LINKS[k], ENVELOPE,
            group=ENVELOPE_GROUP, rgba=_ENVELOPE_RGBA, probe=True, mass=0.0, start=start,
        )
        parent = body
    tool = parent.add_body(name="tool", pos=[0, 0, LINKS[3]])
    _add_joint(tool, 4, (0, 0, 1))
    tool.add_geom(
        name="tool_plate", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[PLATE_RADIUS, PLATE_HALF, 0],
        pos=[0, 0, -PLATE_HALF], rgba=_ARM_RGBA, group=VISUAL_GROUP, mass=1.0,
    )
    _collision_role(tool.geoms[0], probe=False, self_class=True)
    probe = tool.add_geom(
        name="tool_probe", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[0, 0, -PLATE_HALF], mass=0.0,
        size=[PLATE_RADIUS, PLATE_HALF, 0], margin=ENVELOPE, group=ENVELOPE_GROUP, rgba=_ENVELOPE_RGBA,
    )
    _collision_role(probe, probe=True)
    tool.add_site(name="tool", pos=[0, 0, 0], size=[0.05, 0, 0])
    return tool


def _add_joint(body, k: int, axis) -> None:
    body.add_joint(
        name=JOINT_NAMES[k],
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=list(axis),
        range=list(JOINT_LIMITS[k]),
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=ARMATURE,
        actfrclimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        actfrcrange=[-TORQUE_LIMITS[k], TORQUE_LIMITS[k]],
    )


def _set_options(spec: mujoco.MjSpec) -> None:
    spec.compiler.degree = False
    spec.option.timestep = TIMESTEP
    spec.option.gravity = [0, 0, 0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
    spec.option.iterations = SOLVER_ITERATIONS
    spec.option.ls_iterations = LS_ITERATIONS


def arm_spec() -> mujoco.MjSpec:
    """The arm alone (base frame = world frame, servos on every joint), zero gravity."""
    spec = mujoco.MjSpec()
    spec.modelname = "reconfig_arm"
    _set_options(spec)
    add_arm(spec)
    _add_servos(spec)
    return spec


def _add_servos(spec: mujoco.MjSpec) -> None:
    """Position servos ``p1..p5`` (ctrl = reference angle), then velocity servos ``v1..v5``."""
    for kind in ("p", "v"):
        for k, joint in enumerate(JOINT_NAMES):
            act = spec.add_actuator(name=f"{kind}{k + 1}", target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            if kind == "p":
                act.set_to_position(kp=KP)
            else:
                act.set_to_velocity(kv=KV)


def structure_spec(n_slots: int) -> mujoco.MjSpec:
    """Arm, ``n_slots`` mocap structure boxes ``slot{m}``, welded payload, contact sensors."""
    if n_slots < 1:
        raise ValueError("n_slots must be at least 1")
    spec = mujoco.MjSpec()
    spec.modelname = f"reconfig_structure_{n_slots}"
    _set_options(spec)
    add_arm(spec)
    for m in range(n_slots):
        slot = spec.worldbody.add_body(name=f"slot{m}", mocap=True, pos=park_position(m))
        geom = slot.add_geom(
            name=f"slot{m}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.5, 0.5, 0.5],
            rgba=TYPE_COLOURS["structure"], group=VISUAL_GROUP,
        )
        geom.contype, geom.conaffinity, geom.condim = 0, 1, 1
        _soften(geom)
    payload = spec.worldbody.add_body(name="payload", pos=park_position(n_slots))
    payload.add_freejoint(name="payload")
    visual = payload.add_geom(
        name="payload_visual", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.5, 0.5, 0.5], pos=[0, 0, 0.5],
        rgba=TYPE_COLOURS["structure"], group=VISUAL_GROUP, mass=MODULE_MASS,
    )
    _collision_role(visual, probe=False, self_class=True)
    envelope = payload.add_geom(
        name="payload_envelope", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.5 + ENVELOPE] * 3, pos=[0, 0, 0.5],
        rgba=_ENVELOPE_RGBA, group=ENVELOPE_GROUP, mass=0.0,
    )
    _collision_role(envelope, probe=True)
    spec.add_equality(
        name="carry",
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1="tool",
        name2="payload",
        data=[0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0],
        active=False,
    )
    for body1, body2 in ALLOWED_SELF_PAIRS:
        spec.add_exclude(bodyname1=body1, bodyname2=body2)
    _add_servos(spec)
    for name in SENSOR_GEOMS:
        spec.add_sensor(
            name=f"contact_{name}",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            objtype=mujoco.mjtObj.mjOBJ_GEOM,
            objname=name,
            intprm=[_CONTACT_FOUND | _CONTACT_DIST, _REDUCE_MINDIST, 1],
            dim=2,
        )
    spec.add_numeric(name="max_geom_pairs", data=[MAX_GEOM_PAIRS])
    spec.add_numeric(name="max_contact_points", data=[MAX_CONTACT_POINTS])
    return spec


#: Probe geoms, in the order of their contact sensors (2 values each: found, dist): the links
#: probed for clearance first, then the payload, then L1 and the tool plate (its own geometry
#: with a margin, not an envelope).
ENVELOPE_GEOMS = tuple(f"{name}_envelope" for name in PROBED_LINKS) + (
    "payload_envelope", "link1_envelope", "tool_probe")
#: Self-collision geoms of ``SELF_BODIES``, in the order of their sensors after the envelopes'.
SELF_GEOMS = ("link1_visual", "link2_visual", "link3_visual", "link4_visual", "tool_plate", "payload_visual")
SENSOR_GEOMS = ENVELOPE_GEOMS + SELF_GEOMS
#: Probes whose sensor distance is the true one (a margin, not an inflated copy).
MARGIN_PROBES = ("tool_probe",)
_CONTACT_FOUND, _CONTACT_DIST, _REDUCE_MINDIST = 1, 8, 1


def park_position(index: int) -> list[float]:
    """Parking place of slot ``index`` (the payload parks at index ``n_slots``)."""
    return [PARK_DISTANCE + 3.0 * index, PARK_DISTANCE, PARK_DISTANCE]


@dataclasses.dataclass(frozen=True)
class Layout:
    """Addresses in a compiled structure model that trajectories fill in as data."""

    n_slots: int
    slot_mocap: np.ndarray  # (n_slots,)
    slot_geoms: np.ndarray  # (n_slots,)
    arm_qpos: np.ndarray  # (5,)
    payload_qpos: int  # first of 7
    payload_qvel: int  # first of 6
    carry_eq: int
    tool_site: int
    tool_body: int

    @property
    def n_sensors(self) -> int:
        return len(SENSOR_GEOMS)


def layout(model: mujoco.MjModel) -> Layout:
    """Look up the data addresses of a model from ``structure_spec``."""
    def bid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)

    n_slots = sum(1 for b in range(model.nbody) if model.body(b).name.startswith("slot"))
    payload_joint = model.joint("payload")
    return Layout(
        n_slots=n_slots,
        slot_mocap=np.array([model.body_mocapid[bid(f"slot{m}")] for m in range(n_slots)]),
        slot_geoms=np.array([model.geom(f"slot{m}").id for m in range(n_slots)]),
        arm_qpos=np.array([model.jnt_qposadr[model.joint(j).id] for j in JOINT_NAMES]),
        payload_qpos=int(payload_joint.qposadr[0]),
        payload_qvel=int(payload_joint.dofadr[0]),
        carry_eq=int(model.equality("carry").id),
        tool_site=int(model.site("tool").id),
        tool_body=int(bid("tool")),
    )


@functools.lru_cache(maxsize=8)
def _compiled(n_slots: int) -> mujoco.MjModel:
    return structure_spec(n_slots).compile()


def structure_model(n_slots: int) -> mujoco.MjModel:
    """A fresh copy of the compiled structure model with ``n_slots`` module slots."""
    return copy.deepcopy(_compiled(n_slots))


def paint(model: mujoco.MjModel, module_types, carried_type: str | None = None) -> None:
    """Colour slot boxes (and the payload) by module type, for rendering."""
    lay = layout(model)
    for m, name in enumerate(module_types[: lay.n_slots]):
        model.geom_rgba[lay.slot_geoms[m]] = type_colour(name)
    if carried_type is not None:
        model.geom_rgba[model.geom("payload_visual").id] = type_colour(carried_type)


def reduced_model(model: mujoco.MjModel, n_slots: int) -> mujoco.MjModel:
    """The structure model with ``n_slots`` slots and the options of ``model``; with 0 slots, one
    parked slot and collision detection off. Where no envelope touches a slot left out, its
    dynamics, contacts and sensors are those of ``model``."""
    reduced = copy.deepcopy(_compiled(max(n_slots, 1)))
    for name in dir(model.opt):
        if not name.startswith("_"):
            setattr(reduced.opt, name, getattr(model.opt, name))
    if n_slots == 0:
        reduced.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT.value
    return reduced


def for_mjx(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of ``model`` that MJX can simulate: MJX has no cylinder-box collision, so the tool
    plate's envelope does not probe the structure there (its sensor stays empty)."""
    out = copy.deepcopy(model)
    out.geom_contype[out.geom("tool_probe").id] = 0
    return out
