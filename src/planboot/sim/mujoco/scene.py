"""The task's scene as one MuJoCo model, assembled with ``mujoco.MjSpec`` from the task's URDFs.

The same files the PyBullet engine loads: pybullet_data's ``plane.urdf`` (its friction; the floor
itself is a MuJoCo plane at z = 0), the robot with its composed tool (``task.robot_urdf()``), the
fixtures and the object. Each URDF goes through MuJoCo's own URDF compiler (masses, inertias, joint
axes, limits, damping, and the URDF's joint ``friction`` as ``frictionloss``: the Coulomb friction
PyBullet's engine models with a zero-velocity motor), with mesh paths made absolute and
``strippath`` off (MuJoCo's URDF compiler otherwise drops the mesh directories), visual elements
discarded (the collision geometry is rendered in the visual's colour instead), no inertia from
geometry (a URDF link without ``<inertial>`` is massless, as the URDF specification and planboot's
PyBullet loading have it).

**Contacts follow PyBullet's rules**, which MuJoCo's defaults do not:

* no self-collision inside a body's own links (PyBullet's default without ``URDF_USE_SELF_COLLISION``):
  collision bits, robot = ``ROBOT``, static things (floor, fixtures) = ``STATIC``; the robot touches
  static things only. Static geometry (the floor, the robot's fixed base, fixtures, an object's
  fixed base) never collides with other static geometry (MuJoCo skips pairs of bodies welded to the
  world).
* friction and restitution combine as Bullet combines them (``btManifoldResult``): friction
  μ = μ_a μ_b, rolling and spinning friction r = r_a μ_b + r_b μ_a, restitution e = e_a e_b, from each
  URDF link's ``<contact>`` (Bullet's defaults: lateral 0.5, others 0). MuJoCo combines geom
  parameters by their maximum instead. So the object's contacts with static geometry are explicit
  ``<pair>`` s carrying the combined values; its contacts with the robot are MuJoCo's own (dynamic)
  ones with the object's geoms given precedence (``priority``) and the values combined with the
  robot's, when every robot link has the same ``<contact>`` (the KUKA), else pairs too (the t-ball's
  paddle has its own friction). The robot's contacts with the floor and fixtures use the geoms' own
  friction (MuJoCo's maximum).
* MuJoCo has no restitution coefficient. The object's contacts get ``solref =
  (sim.mujoco.contact_timeconst, ζ)`` with the damping ratio ζ at which MuJoCo, at this time step,
  rebounds a simulated impact at the combined restitution e (:func:`restitution_dampratio`,
  calibrated by bisection; e = 0, Bullet's default, aims at a rebound of 0.01). The rebound varies
  by about ±8 % with the impact speed (measured from 0.5 to 8 m/s); above about 0.6 (at 0.02 s and
  240 Hz) MuJoCo cannot rebound, and the contact gets that maximum.

**The arm's velocity motors are constraints, as PyBullet's are.** PyBullet's ``VELOCITY_CONTROL``
motor is a row of its constraint solver: the impulse that brings the joint to the commanded velocity
within the step, bounded by the effort limit. A MuJoCo velocity actuator is a force computed from the
current velocity: stiff enough to track, it overshoots whenever its force is clamped (bang-bang
between ±effort on the light wrist joints, measured: 50 rad/s oscillations at the t-ball's home).
MuJoCo's constraint with that shape is dry friction (``frictionloss``: drives a velocity to zero with
a bounded force). So each arm joint gets a *driver*: a hidden hinge of huge inertia whose velocity is
the command (``command_velocity`` writes it), and a fixed tendon ``q_arm − q_driver`` whose
frictionloss is the joint's effort limit: the solver drives ``q̇_arm − q̇_cmd`` to zero with at most
±effort, together with the contacts and joint limits, as Bullet does. The drivers' inertia (1e6) is
left out of the solver's scale (``stat.meaninertia``) and its tolerance is 1e-10: otherwise it stops
while the motors slip (a held arm crept 0.04 rad in 5 s). How stiff a motor is, is its constraint's
impedance d (``[sim.mujoco] motor_impedance``): each step a motor leaves a velocity error of about
(1 − d) h a₀ (a₀: the joint's acceleration without it, h the step), so a held arm creeps by that,
while the solver works harder the closer d is to 1 (the friction row's regularisation is ∝ 1 − d,
and Newton's line search crosses its kinks more often). At the default 0.999 a held arm creeps
2.5e-3 rad in 5 s, as PyBullet's (2.3e-3); at MuJoCo's stiffest, 0.9999, 5e-4 rad, and the t-ball
steps 1.27× slower (the drawer 1.1×). Other movable robot joints (fingers) get stiff position
actuators holding them where a reset leaves them, integrated implicitly (``implicitfast``).
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from planboot.errors import TaskError
from planboot.kinematics.urdf import _absolute_meshes, parse_urdf
from planboot.sim.mujoco.gl import import_mujoco

mujoco = import_mujoco()

# collision bits: contype / conaffinity
STATIC = 1  # the floor, fixtures, fixed bases
ROBOT = 2
OBJECT = 4
# Bullet's defaults for a link without <contact> (btCollisionObject)
BULLET_FRICTION = 0.5
# held (non-arm) robot joints: position servos this stiff, at most this strong when the URDF gives no effort
HOLD_KP = 1e4
HOLD_KV = 1e2
HOLD_FORCE = 500.0  # PyBullet's default force of a POSITION_CONTROL motor
# the arm's velocity motors (see the module docstring): the driver joint's inertia (its velocity is
# the command, unmoved by the motor's reaction) and the constraint's time constant (in physics
# steps: two is the stiffest MuJoCo allows); its impedance is [sim.mujoco] motor_impedance
MOTOR_ARMATURE = 1e6
MOTOR_STEPS = 2.0
LIMIT_IMPEDANCE = 0.9999  # of the joint limits: MuJoCo's stiffest
SOLVER_TOLERANCE = 1e-10
LIMIT_DAMPRATIO = 4.0


@dataclass(frozen=True)
class Contact:
    """A URDF link's ``<contact>`` values, Bullet's defaults for those it leaves out."""

    lateral: float = BULLET_FRICTION
    rolling: float = 0.0
    spinning: float = 0.0
    restitution: float = 0.0


def combine(a: Contact, b: Contact) -> Contact:
    """Bullet's combination of two colliders' parameters (``btManifoldResult::calculateCombined*``)."""
    clamp = lambda v: min(max(v, -10.0), 10.0)  # noqa: E731 - Bullet's MAX_FRICTION
    return Contact(
        lateral=clamp(a.lateral * b.lateral),
        rolling=clamp(a.rolling * b.lateral + b.rolling * a.lateral),
        spinning=clamp(a.spinning * b.lateral + b.spinning * a.lateral),
        restitution=a.restitution * b.restitution,
    )


def _condim(c: Contact) -> int:
    """MuJoCo's contact dimension for these parameters: 3 (sliding), 4 (+ spinning), 6 (+ rolling)."""
    return 6 if c.rolling > 0 else 4 if c.spinning > 0 else 3


# MuJoCo's contact impedance (its default solimp): the calibration below holds for this one
CONTACT_SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)
NO_BOUNCE = 0.01  # the rebound aimed at for Bullet's restitution 0 (MuJoCo's damping ratio 1 rebounds 0.12)
IMPACT_SPEED = 2.0  # m/s, of the calibration's impact


def rebound(dampratio: float, timeconst: float, timestep: float) -> float:
    """The restitution MuJoCo gives a contact of ``solref = (timeconst, dampratio)``: a sphere's
    rebound speed over its impact speed (``IMPACT_SPEED``) against a fixed box, no gravity."""
    xml = f"""<mujoco><option timestep="{timestep!r}" gravity="0 0 0" integrator="implicitfast"/>
      <worldbody><geom name="wall" type="box" size="0.2 0.2 0.05" contype="0" conaffinity="0"/>
        <body pos="0 0 0.1"><freejoint/>
          <geom name="ball" type="sphere" size="0.045" mass="0.17" contype="0" conaffinity="0"/></body>
      </worldbody>
      <contact><pair geom1="ball" geom2="wall" condim="1" solref="{timeconst!r} {dampratio!r}"
        solimp="{" ".join(map(repr, CONTACT_SOLIMP))}"/></contact></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qvel[2] = -IMPACT_SPEED
    for _ in range(int(1.0 / timestep)):
        mujoco.mj_step(m, d)
        if d.qpos[2] > 0.1:
            break
    return max(float(d.qvel[2]), 0.0) / IMPACT_SPEED


@functools.lru_cache(maxsize=256)
def restitution_dampratio(e: float, timeconst: float, timestep: float) -> float:
    """The damping ratio ζ of ``solref = (timeconst, ζ)`` at which MuJoCo rebounds a contact at
    ``e`` times its impact speed, calibrated on a simulated impact (:func:`rebound`: bisection on
    log ζ). A linear spring-damper's formula, ζ = −ln e / √(π² + ln² e), is wrong here: measured at
    240 Hz, ζ = 1 rebounds 0.12 (not 0) and ζ = 0.11 gains energy (1.3). ``e <= 0`` (Bullet's
    default) aims at ``NO_BOUNCE``; an ``e`` above what MuJoCo can give at this time constant and step
    (about 0.6 at 0.02 s and 240 Hz, at ζ = 0.2, below which it is not monotone) gets that maximum."""
    target = max(float(e), NO_BOUNCE)
    lo, hi = 0.2, 64.0  # rebound decreases from lo to hi
    if target >= rebound(lo, timeconst, timestep):
        return lo
    for _ in range(14):
        mid = math.sqrt(lo * hi)
        if rebound(mid, timeconst, timestep) > target:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


@dataclass
class UrdfInfo:
    """What MuJoCo's URDF compiler drops and the scene needs: per link, its ``<contact>`` and the
    colour of each collision element (from the visuals)."""

    contact: dict[str, Contact] = field(default_factory=dict)
    rgba: dict[str, list[tuple[float, float, float, float]]] = field(default_factory=dict)  # per collision


def _float(el, attr="value", default=0.0) -> float:
    try:
        return float(el.get(attr, default))
    except (TypeError, ValueError):
        return default


def read_urdf(path: Path) -> tuple[ET.Element, UrdfInfo]:
    """The URDF's XML (mesh paths made absolute) and what MuJoCo's compiler does not read."""
    root = ET.parse(path).getroot()
    _absolute_meshes(root, path.parent)
    colours = {}
    for m in root.findall("material"):
        c = m.find("color")
        if m.get("name") and c is not None and c.get("rgba"):
            colours[m.get("name")] = tuple(float(v) for v in c.get("rgba").split())
    info = UrdfInfo()
    for link in root.findall("link"):
        name = link.get("name")
        c = link.find("contact")
        if c is not None:
            get = lambda tag, d, c=c: _float(c.find(tag), default=d) if c.find(tag) is not None else d  # noqa: E731
            info.contact[name] = Contact(
                get("lateral_friction", BULLET_FRICTION),
                get("rolling_friction", 0.0),
                get("spinning_friction", 0.0),
                get("restitution", 0.0),
            )
        # a collision element takes the colour of the visual at its place when the link has as many
        # of each (boxes drawn as they collide), else the first visual's
        visuals = link.findall("visual")
        rgbas = []
        for vis in visuals:
            mat = vis.find("material")
            rgba = None
            if mat is not None:
                col = mat.find("color")
                rgba = (
                    tuple(float(v) for v in col.get("rgba").split())
                    if col is not None
                    else colours.get(mat.get("name"))
                )
            rgbas.append(rgba if rgba is not None and len(rgba) == 4 else None)
        n = len(link.findall("collision"))
        if rgbas and any(r is not None for r in rgbas):
            first = next(r for r in rgbas if r is not None)
            info.rgba[name] = [(rgbas[k] or first) if len(rgbas) == n else first for k in range(n)]
    return root, info


def urdf_spec(path: Path) -> tuple[mujoco.MjSpec, UrdfInfo]:
    """One URDF as an MjSpec, through MuJoCo's URDF compiler, with every geom named
    ``<link>/<k>`` (pairs need names) and coloured like the link's visual."""
    root, info = read_urdf(path)
    for el in root.findall("mujoco"):
        root.remove(el)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(
        mj,
        "compiler",
        strippath="false",
        discardvisual="true",
        fusestatic="false",
        inertiafromgeom="false",
        balanceinertia="true",
    )
    try:
        spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    except ValueError as e:
        raise TaskError(f"MuJoCo cannot read {str(path)!r}: {e}") from None
    for body in spec.bodies:
        if body.name == "world":
            continue
        for k, g in enumerate(body.geoms):
            g.name = f"{body.name}/{k}"
            if body.name in info.rgba and k < len(info.rgba[body.name]):
                g.rgba = info.rgba[body.name][k]
    return spec, info


def quat_wxyz(rpy) -> np.ndarray:
    """URDF / PyBullet roll-pitch-yaw (fixed axes x, y, z) as MuJoCo's (w, x, y, z) quaternion."""
    x, y, z, w = Rotation.from_euler("xyz", list(rpy)).as_quat()
    return np.array([w, x, y, z])


def fit_primitives(path: Path) -> dict[str, tuple]:
    """For each mesh geom of the URDF (named as :func:`urdf_spec` names them): the primitive that
    replaces it in ``collision = "primitive"``, as (type, size, pos, quat) in its body's frame.

    The mesh's bounding box in its own (principal) frame, as MuJoCo's compiler places it, gets the
    smaller of two shapes: a capsule along its longest side (radius: the larger of the other two
    half-sides) and a cylinder along its shortest (the flange, a disc, is a cylinder)."""
    spec, _ = urdf_spec(path)
    model = spec.compile()
    out = {}
    turn = {
        0: np.array([math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0]),  # z onto x (about y)
        1: np.array([math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0]),  # z onto y (about x)
        2: np.array([1.0, 0.0, 0.0, 0.0]),
    }
    for g in range(model.ngeom):
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        mesh = model.geom_dataid[g]
        start = model.mesh_vertadr[mesh]
        v = model.mesh_vert[start : start + model.mesh_vertnum[mesh]]
        lo, hi = v.min(axis=0), v.max(axis=0)
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        order = np.argsort(half)  # shortest, middle, longest
        r_cap = half[order[1]]
        cap_half = half[order[2]] - r_cap
        r_cyl, cyl_half = half[order[2]], half[order[0]]
        v_cap = math.pi * r_cap**2 * 2 * cap_half + 4 / 3 * math.pi * r_cap**3
        v_cyl = math.pi * r_cyl**2 * 2 * cyl_half
        if cap_half > 1e-4 and v_cap <= v_cyl:
            kind, size, axis = mujoco.mjtGeom.mjGEOM_CAPSULE, [r_cap, cap_half, 0.0], int(order[2])
        else:
            kind, size, axis = mujoco.mjtGeom.mjGEOM_CYLINDER, [r_cyl, cyl_half, 0.0], int(order[0])
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, model.geom_quat[g])
        pos = model.geom_pos[g] + R.reshape(3, 3) @ centre
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, model.geom_quat[g], turn[axis])
        out[model.geom(g).name] = (kind, size, pos, quat)
    return out


@dataclass
class Part:
    """One URDF placed in the scene: the names its elements got (with ``prefix``)."""

    prefix: str
    info: UrdfInfo
    geoms: list[str]  # every geom, prefixed
    geom_link: dict[str, str]  # prefixed geom -> its URDF link
    root_body: str  # prefixed name of the URDF's root link's body
    static: set[str]  # prefixed geoms welded to the world (every joint from the root fixed, fixed base)


def _attach(spec: mujoco.MjSpec, path: Path, prefix: str, position, rpy, *, free: bool = False) -> Part:
    child, info = urdf_spec(path)
    body = child.worldbody.first_body()
    frame = spec.worldbody.add_frame(pos=list(position), quat=list(quat_wxyz(rpy)))
    geom_link = {}
    for b in child.bodies:
        if b.name != "world":
            for g in b.geoms:
                geom_link[prefix + g.name] = b.name
    static_links = set()
    if not free:
        urdf = parse_urdf(path)
        static_links = {
            link
            for link in urdf.links
            if all(urdf.joints[j].type == "fixed" for j in urdf.chain_joints(link, movable_only=False))
        }
    if free:
        body.add_freejoint()
    attached = frame.attach_body(body, prefix, "")
    return Part(
        prefix,
        info,
        list(geom_link),
        geom_link,
        attached.name,
        {g for g, link in geom_link.items() if link in static_links},
    )


@dataclass
class Scene:
    """The compiled model and what the engine needs to find in it."""

    model: mujoco.MjModel
    arm_joints: list[str]
    motor_joints: list[str]  # one per arm joint: its motor's driver (command_velocity sets its velocity)
    held_joints: list[str]
    object_joint: str | None  # None: a free object
    object_body: str
    n_object_pairs: int
    fixture_bodies: list[str] = field(default_factory=list)  # each fixture's root body, in task order


def without_drivers_inertia(model: mujoco.MjModel, n_drivers: int) -> None:
    """Take the motors' ``n_drivers`` drivers out of ``model.stat.meaninertia`` (as the compiler, or
    ``mj_setConst``, computed it at qpos0). The solver's tolerance is relative to the mean diagonal
    inertia: the drivers' would make it 1e7 times too large and stop the solver before it starts."""
    if model.nv > n_drivers:
        driver_diag = MOTOR_ARMATURE + 1.0  # armature + the driver body's unit inertia about its axis
        model.stat.meaninertia = (model.stat.meaninertia * model.nv - n_drivers * driver_diag) / (model.nv - n_drivers)


def build_scene(task) -> Scene:
    """The task's scene (see the module docstring) compiled at ``task.sim.physics_hz``."""
    import pybullet_data

    mjs = task.sim.mujoco
    spec = mujoco.MjSpec()
    spec.modelname = task.name
    spec.compiler.degree = False
    # no fusestatic: with attached URDFs, MuJoCo 3.3.7 crashes freeing such a spec (mjCBody's destructor)
    spec.compiler.fusestatic = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.fitaabb = True
    # a URDF inertia that violates the triangle inequality (pybullet_data's xArm6), which PyBullet takes
    # as it is and MuJoCo refuses, is balanced (MuJoCo raises its two smaller moments to the largest)
    spec.compiler.balanceinertia = True  # "primitive" collision: capsules fitted to each mesh's bounding box
    spec.option.timestep = 1.0 / task.sim.physics_hz
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # MuJoCo's default (1e-8) lets the solver stop while the motors still slip (a held arm crept
    # 0.04 rad in 5 s, measured; at motor_impedance 0.999, 0.06 rad); at 1e-10 it creeps 5e-4 rad
    # (0.9999) or 2.5e-3 (0.999, the default), against PyBullet's 2.3e-3
    spec.option.tolerance = SOLVER_TOLERANCE
    spec.visual.global_.fovy = 60.0  # PyBullet's camera
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    spec.visual.headlight.ambient = [0.4, 0.4, 0.4]
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]

    # the floor: pybullet_data's plane.urdf is a 200 m box under z = 0; here the plane z = 0 itself
    plane = Path(pybullet_data.getDataPath()) / "plane.urdf"
    _, plane_info = read_urdf(plane)
    floor_contact = next(iter(plane_info.contact.values()), Contact())
    # rendered as PyBullet's: a checkered floor (1 m squares) under a light sky; the plane collides
    # everywhere, its size is only what is drawn
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.95, 0.95, 0.97],
        rgb2=[0.75, 0.8, 0.9],
        width=64,
        height=64,
    )
    spec.add_texture(
        name="checker",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.94, 0.94, 0.94],
        rgb2=[0.63, 0.73, 0.89],
        width=512,
        height=512,
    )
    floor_material = spec.add_material(name="floor", texrepeat=[0.5, 0.5], texuniform=True)
    textures = list(floor_material.textures)  # a copy: assigned back whole
    textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "checker"
    floor_material.textures = textures
    floor = spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[30, 30, 0.05],
        material="floor",
        contype=STATIC,
        conaffinity=0,
    )
    floor.friction = [floor_contact.lateral, max(floor_contact.spinning, 0.0), max(floor_contact.rolling, 0.0)]
    statics = [("floor", floor_contact)]  # (geom, its contact parameters): all welded to the world

    # the robot (fixed base: the URDF's root link has no joint, so it is welded to the world)
    r = task.robot
    robot_path = Path(task.robot_urdf())
    robot = _attach(spec, robot_path, "robot/", r.base_position, r.base_rpy)
    urdf = parse_urdf(robot_path)
    arm = urdf.chain_joints(r.ee_link)
    held = [j for j in urdf.movable_joints() if j not in arm]
    primitives = fit_primitives(robot_path) if mjs.collision == "primitive" else {}
    for name in list(robot.geoms):
        g = spec.geom(name)
        g.contype, g.conaffinity = ROBOT, STATIC
        c = robot.info.contact.get(robot.geom_link[name], Contact())
        g.friction = [c.lateral, c.spinning, c.rolling]
        fit = primitives.get(name[len(robot.prefix) :])
        if fit is not None:
            # the mesh stays, to be rendered (no contact); the primitive collides instead (not rendered)
            kind, size, pos, quat = fit
            prim = g.parent.add_geom(
                name=name + "/primitive",
                type=kind,
                size=size,
                pos=pos,
                quat=quat,
                contype=ROBOT,
                conaffinity=STATIC,
                group=3,
                friction=g.friction,
                rgba=g.rgba,
            )
            robot.geoms[robot.geoms.index(name)] = prim.name
            robot.geom_link[prim.name] = robot.geom_link[name]
            if name in robot.static:
                robot.static.add(prim.name)
            g.contype = g.conaffinity = 0
            g.group = 1

    # fixtures: static
    fixture_bodies = []
    for i, f in enumerate(task.fixtures):
        part = _attach(spec, Path(task.resolve(f.urdf)), f"fixture{i}/", f.base_position, f.base_rpy)
        fixture_bodies.append(part.root_body)
        for name in part.geoms:
            g = spec.geom(name)
            g.contype, g.conaffinity = STATIC, 0
            c = part.info.contact.get(part.geom_link[name], Contact())
            g.friction = [c.lateral, c.spinning, c.rolling]
            statics.append((name, c))

    # the object: every contact with Bullet's combined parameters (see the module docstring)
    o = task.object
    obj = _attach(spec, Path(task.resolve(o.urdf)), "object/", o.base_position, o.base_rpy, free=o.free)
    robot_contacts = {robot.info.contact.get(robot.geom_link[name], Contact()) for name in robot.geoms}
    robot_contact = robot_contacts.pop() if len(robot_contacts) == 1 else None  # one for every link
    partners = [(name, c, True) for name, c in statics]
    if robot_contact is None:
        partners += [
            (name, robot.info.contact.get(robot.geom_link[name], Contact()), name in robot.static)
            for name in robot.geoms
        ]
    dampratio = lambda e: restitution_dampratio(e, mjs.contact_timeconst, spec.option.timestep)  # noqa: E731
    n_pairs = 0
    for name in obj.geoms:
        a = obj.info.contact.get(obj.geom_link[name], Contact())
        g = spec.geom(name)
        if robot_contact is None:
            g.contype = g.conaffinity = 0  # explicit pairs only
        else:
            # against the robot through MuJoCo's own collision detection (its broadphase: 25 % faster
            # than a pair per geom, measured): the object's geoms outrank the robot's (priority), so
            # their parameters, combined with the robot's, are the contact's
            c = combine(a, robot_contact)
            g.contype, g.conaffinity, g.priority = OBJECT, ROBOT, 1
            g.condim = _condim(c)
            g.friction = [c.lateral, c.spinning, c.rolling]
            g.solref = [mjs.contact_timeconst, dampratio(c.restitution)]
        for other, b, other_static in partners:
            if other_static and name in obj.static:
                continue  # both welded to the world (the cabinet on the floor): MuJoCo's own rule
            c = combine(a, b)
            spec.add_pair(
                name=f"{name}~{other}",
                geomname1=name,
                geomname2=other,
                condim=_condim(c),
                friction=[c.lateral, c.lateral, c.spinning, c.rolling, c.rolling],
                solref=[mjs.contact_timeconst, dampratio(c.restitution)],
            )
            n_pairs += 1

    # the arm's velocity motors: constraints, as PyBullet's (see motor_joints); holds on other joints
    effort = np.asarray(r.effort_limits, dtype=float)
    timeconst = MOTOR_STEPS / task.sim.physics_hz
    for name, e in zip(arm, effort):
        drv = spec.worldbody.add_body(name=f"motor/{name}", mass=1.0, inertia=[1.0, 1.0, 1.0], explicitinertial=True)
        drv.add_joint(name=f"motor/{name}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], armature=MOTOR_ARMATURE)
        t = spec.add_tendon(
            name=f"motor/{name}",
            frictionloss=float(e),
            solref_friction=[timeconst, 1.0],
            solimp_friction=[mjs.motor_impedance, mjs.motor_impedance, 0.001, 0.5, 2.0],
        )
        t.wrap_joint("robot/" + name, 1.0)
        t.wrap_joint(f"motor/{name}", -1.0)
    for name in held:
        act = spec.add_actuator(name=f"hold/{name}", target="robot/" + name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=HOLD_KP, kv=HOLD_KV)
        force = urdf.joints[name].effort or HOLD_FORCE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-force, force]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    # Joint limits as PyBullet's: held (MuJoCo's default impedance let a motor push joint 1 0.07 rad
    # past its limit where PyBullet holds it within 1e-7; at 0.9999, 2e-5) and dead (a door slammed
    # shut at 5 rad/s rebounded 0.34 rad at damping ratio 1, the discrete step overshooting; none at
    # LIMIT_DAMPRATIO, as PyBullet with the microwave's joint_erp = 0.01)
    for j in spec.joints:
        if j.type in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE) and not j.name.startswith("motor/"):
            j.solref_limit = [MOTOR_STEPS / task.sim.physics_hz, LIMIT_DAMPRATIO]
            j.solimp_limit = [LIMIT_IMPEDANCE, LIMIT_IMPEDANCE, 0.001, 0.5, 2.0]
    try:
        model = spec.compile()
    except ValueError as e:
        raise TaskError(f"MuJoCo cannot compile the task's scene: {e}") from None
    without_drivers_inertia(model, len(arm))
    return Scene(
        model,
        ["robot/" + j for j in arm],
        [f"motor/{j}" for j in arm],
        ["robot/" + j for j in held],
        None if o.free else "object/" + o.joint,
        obj.root_body,
        n_pairs,
        fixture_bodies,
    )
