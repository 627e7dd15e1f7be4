"""A small URDF reader: the kinematic tree (links, joints, origins, axes, limits) and nothing else.

It is what the planner's kinematic model is built from. Geometry and inertia stay with PyBullet,
except for collision spheres (a free object's contact point is on its sphere). :func:`compose_tool`
fixes a tool's URDF to a link of an arm's URDF, so that arm and tool load as one robot.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planboot.errors import TaskError
from planboot.io import atomic_write_bytes


class UrdfError(TaskError):
    """A URDF file is missing, malformed or inconsistent."""


JOINT_TYPES = (
    "revolute",
    "continuous",
    "prismatic",
    "fixed",
    "floating",
    "planar",
    "spherical",
)  # spherical: PyBullet's


@dataclass(frozen=True)
class Joint:
    name: str
    type: str  # revolute, continuous, prismatic, fixed, floating, planar
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    damping: float = 0.0
    friction: float = 0.0
    velocity: float = 0.0  # the <limit velocity> (0 when not given)
    effort: float = 0.0  # the <limit effort> (0 when not given)

    @property
    def movable(self) -> bool:
        return self.type in ("revolute", "continuous", "prismatic")


@dataclass
class Urdf:
    path: Path
    name: str
    links: list[str]
    joints: dict[str, Joint] = field(default_factory=dict)
    sphere_radius: dict[str, float] = field(default_factory=dict)  # link -> its first collision sphere

    def movable_joints(self) -> list[str]:
        return [n for n, j in self.joints.items() if j.movable]

    @property
    def root(self) -> str:
        children = {j.child for j in self.joints.values()}
        roots = [l for l in self.links if l not in children]
        return roots[0]

    def parent_joint(self, link: str) -> Joint | None:
        for j in self.joints.values():
            if j.child == link:
                return j
        return None

    def chain_joints(self, link: str, movable_only: bool = True) -> list[str]:
        """Names of the joints from the root to ``link``, root first."""
        chain = []
        j = self.parent_joint(link)
        while j is not None:
            if j.movable or not movable_only:
                chain.append(j.name)
            j = self.parent_joint(j.parent)
        return chain[::-1]


def _floats(text: str | None, n: int, default: float | None, where: str) -> np.ndarray:
    """``n`` finite numbers from an attribute; ``default`` when it is absent (None: required)."""
    if text is None:
        if default is None:
            raise UrdfError(f"{where}: missing; expected {n} number{'s' if n > 1 else ''}")
        return np.full(n, default)
    try:
        v = np.array([float(x) for x in text.split()])
    except ValueError:
        raise UrdfError(f"{where}: got {text!r}; expected {n} numbers") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise UrdfError(f"{where}: got {text!r}; expected {n} finite numbers")
    return v


# The shapes PyBullet's URDF loader knows, with their required attributes (positive numbers; box: 3)
_SHAPES = {
    "box": ("size",),
    "cylinder": ("radius", "length"),
    "capsule": ("radius", "length"),
    "sphere": ("radius",),
    "mesh": (),
    "plane": (),
}


def _check_link_body(path: Path, link) -> None:
    """What PyBullet needs of a link's shapes and inertia, checked here so that a bad URDF gets a
    one-line message at load time instead of ``pybullet.error: Cannot load URDF file`` (or worse)
    when the simulator starts."""
    name = link.get("name")
    for kind in ("visual", "collision"):
        for el in link.findall(kind):
            where = f"URDF {path.name} link {name!r} <{kind}>"
            geometry = el.find("geometry")
            if geometry is None:
                raise UrdfError(f"{where}: no <geometry>; expected one")
            shapes = [c for c in geometry if c.tag in _SHAPES]  # PyBullet ignores other elements there
            if len(shapes) != 1:
                got = [c.tag for c in geometry if isinstance(c.tag, str)]
                raise UrdfError(f"{where}: <geometry> holds {got}; expected exactly one of {', '.join(_SHAPES)}")
            shape = shapes[0]
            for attr in _SHAPES[shape.tag]:
                n = 3 if attr == "size" else 1
                v = _floats(shape.get(attr), n, None, f"{where} {shape.tag} {attr}")
                if not np.all(v >= 0):
                    raise UrdfError(f"{where} {shape.tag} {attr}: got {shape.get(attr)!r}; expected numbers >= 0")
            if shape.tag == "mesh":
                mesh = shape.get("filename")
                if not mesh:
                    raise UrdfError(f"{where} mesh: no filename; expected a mesh file")
                # PyBullet fails on a missing mesh file ("Could not parse ... element"); package:// and
                # file:// names are resolved by its search path
                if "://" not in mesh:
                    file = Path(mesh) if Path(mesh).is_absolute() else path.parent / mesh
                    if not file.is_file():
                        raise UrdfError(f"{where} mesh: file {mesh!r} not found (relative to {str(path.parent)!r})")
    inertial = link.find("inertial")
    if inertial is not None:
        where = f"URDF {path.name} link {name!r} <inertial>"
        mass = inertial.find("mass")
        if mass is None:
            raise UrdfError(f'{where}: no <mass>; expected <mass value="..."/>')
        if not float(_floats(mass.get("value"), 1, None, f"{where} mass")[0]) >= 0:
            raise UrdfError(f"{where} mass: got {mass.get('value')!r}; expected a number >= 0")
        inertia = inertial.find("inertia")
        if inertia is None:
            raise UrdfError(f"{where}: no <inertia>; expected <inertia ixx=... iyy=... izz=.../>")
        for attr in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"):
            default = None if attr in ("ixx", "iyy", "izz") else 0.0
            _floats(inertia.get(attr), 1, default, f"{where} inertia {attr}")


def parse_urdf(path: str | Path) -> Urdf:
    path = Path(path)
    if not path.is_file():
        raise UrdfError(f"URDF {str(path)!r} not found")
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, LookupError, ValueError) as e:  # LookupError, ValueError: the declared encoding
        raise UrdfError(f"URDF {str(path)!r}: malformed XML: {e}") from None
    if root.tag != "robot":
        raise UrdfError(f"URDF {str(path)!r}: root element is <{root.tag}>; expected <robot>")
    if root.get("name") is None:
        raise UrdfError(f'URDF {str(path)!r}: <robot> has no name; expected <robot name="...">')
    links = [l.get("name") for l in root.findall("link")]
    if not links or any(l is None for l in links):
        raise UrdfError(f"URDF {str(path)!r}: expected named <link> elements")
    for i, l in enumerate(links):
        # PyBullet fails on an empty name and crashes on a repeated one; names go into one-line messages
        if not l or not l.isprintable():
            raise UrdfError(f"URDF {path.name}: link name {l!r}; expected a non-empty printable name")
        if l in links[:i]:
            raise UrdfError(f"URDF {path.name}: link name {l!r} is used twice; expected unique link names")
    urdf = Urdf(path=path, name=root.get("name"), links=links)
    for link in root.findall("link"):
        _check_link_body(path, link)
        sphere = link.find("collision/geometry/sphere")
        if sphere is not None:
            where = f"URDF {path.name} link {link.get('name')!r} sphere radius"
            r = float(_floats(sphere.get("radius"), 1, 0.0, where)[0])
            if not r > 0:
                raise UrdfError(f"{where}: got {r!r}; expected a positive radius")
            urdf.sphere_radius[link.get("name")] = r
    for j in root.findall("joint"):
        name = j.get("name")
        where = f"URDF {path.name} joint {name!r}"
        jtype = j.get("type")
        parent, child = j.find("parent"), j.find("child")
        if name is None or jtype is None or parent is None or child is None:
            raise UrdfError(f"{where}: expected name, type, <parent> and <child>")
        if not name or not name.isprintable():
            raise UrdfError(f"{where}: expected a non-empty printable joint name")
        if name in urdf.joints:
            raise UrdfError(f"{where}: the name is used twice; expected unique joint names")
        if jtype not in JOINT_TYPES:
            raise UrdfError(f"{where}: type {jtype!r}; expected one of {', '.join(JOINT_TYPES)}")
        origin = j.find("origin")
        axis = j.find("axis")
        limit = j.find("limit")
        dyn = j.find("dynamics")
        ax = _floats(axis.get("xyz") if axis is not None else None, 3, 0.0, f"{where} axis")
        if axis is None:
            ax = np.array([1.0, 0.0, 0.0])
        if jtype in ("revolute", "continuous", "prismatic"):
            n = np.linalg.norm(ax)
            if n < 1e-9:
                raise UrdfError(f"{where} axis: got zero vector; expected a direction")
            ax = ax / n
        lo, hi = -np.inf, np.inf
        vel = effort = 0.0
        if limit is not None and limit.get("velocity") is not None:
            vel = float(_floats(limit.get("velocity"), 1, 0.0, f"{where} velocity")[0])
        if limit is not None and limit.get("effort") is not None:
            effort = float(_floats(limit.get("effort"), 1, 0.0, f"{where} effort")[0])
        if jtype in ("revolute", "prismatic"):
            if limit is None:
                raise UrdfError(f"{where}: {jtype} joint needs a <limit>")
            lo = float(_floats(limit.get("lower", "0"), 1, 0.0, f"{where} lower")[0])
            hi = float(_floats(limit.get("upper", "0"), 1, 0.0, f"{where} upper")[0])
            if lo > hi:
                raise UrdfError(f"{where}: lower limit {lo} > upper limit {hi}")
        urdf.joints[name] = Joint(
            name=name,
            type=jtype,
            parent=parent.get("link"),
            child=child.get("link"),
            xyz=_floats(origin.get("xyz") if origin is not None else None, 3, 0.0, f"{where} xyz"),
            rpy=_floats(origin.get("rpy") if origin is not None else None, 3, 0.0, f"{where} rpy"),
            axis=ax,
            lower=lo,
            upper=hi,
            damping=float(_floats(dyn.get("damping") if dyn is not None else None, 1, 0.0, f"{where} damping")[0]),
            friction=float(_floats(dyn.get("friction") if dyn is not None else None, 1, 0.0, f"{where} friction")[0]),
            velocity=vel,
            effort=effort,
        )
    for j in urdf.joints.values():
        for l in (j.parent, j.child):
            if l not in urdf.links:
                raise UrdfError(f"URDF {path.name} joint {j.name!r}: link {l!r} is not defined")
    # a tree: one root, one parent joint per other link, every link reachable from the root (PyBullet
    # crashes on two roots or two parents; a cycle would make chain_joints loop forever)
    parent_of: dict[str, str] = {}
    for j in urdf.joints.values():
        if j.child in parent_of:
            raise UrdfError(
                f"URDF {path.name}: link {j.child!r} is the child of joints {parent_of[j.child]!r} "
                f"and {j.name!r}; expected a tree (one parent joint per link)"
            )
        parent_of[j.child] = j.name
    roots = [l for l in links if l not in parent_of]
    if not roots:
        raise UrdfError(
            f"URDF {path.name}: no root link, every link is the child of a joint (the joints form "
            "a cycle); expected a tree"
        )
    if len(roots) > 1:
        raise UrdfError(
            f"URDF {path.name}: {len(roots)} root links {roots}; expected one, the other links "
            "children of joints (a tree)"
        )
    reached, todo = set(roots), list(roots)
    while todo:
        l = todo.pop()
        for j in urdf.joints.values():
            if j.parent == l and j.child not in reached:
                reached.add(j.child)
                todo.append(j.child)
    if len(reached) != len(links):
        loop = next(l for l in links if l not in reached)
        raise UrdfError(
            f"URDF {path.name}: link {loop!r} is not connected to the root link {roots[0]!r} "
            "(its joints form a cycle); expected a tree"
        )
    return urdf


def _absolute_meshes(root: ET.Element, base: Path) -> None:
    """Make relative file names (meshes, textures) absolute: the rewritten file lives elsewhere. A
    ``package://pkg/...`` name is looked up as PyBullet does, relative to the URDF's directory (and
    its parents); found, it becomes an absolute path."""
    for el in root.iter():
        name = el.get("filename", "") if el.tag in ("mesh", "texture") else ""
        if not name or os.path.isabs(name):
            continue
        if name.startswith("package://"):
            rest = name[len("package://") :]
            found = next((d / rest for d in (base, *base.parents) if (d / rest).is_file()), None)
            if found is not None:
                el.set("filename", str(found.resolve()))
        elif "://" not in name:
            el.set("filename", str((base / name).resolve()))


def _cache_file(data: bytes, stem: str, cache_dir: str | Path | None = None) -> Path:
    """Write ``data`` atomically to the cache (``cache_dir``, ``$PLANBOOT_CACHE`` or the system temp
    directory) under a name that hashes it, so every process finds the same file and concurrent
    writers cannot clash."""
    digest = hashlib.sha256(data).hexdigest()[:16]
    root_dir = Path(cache_dir or os.environ.get("PLANBOOT_CACHE") or Path(tempfile.gettempdir()) / "planboot")
    out = root_dir / f"{stem}_{digest}.urdf"
    if not out.exists():
        atomic_write_bytes(out, data)
    return out


@dataclass(frozen=True)
class MassFix:
    """What :func:`with_massless_frames` did to a URDF: the file to load, the links it made massless
    frames, and the links without ``<inertial>`` that it left alone (PyBullet gives each 1 kg)."""

    path: Path
    massless: tuple[str, ...] = ()
    unmassed: tuple[str, ...] = ()


def with_massless_frames(path: str | Path, fixed_base: bool = True, cache_dir: str | Path | None = None) -> MassFix:
    """The URDF as PyBullet should load it: every link without ``<inertial>`` that hangs on a fixed
    joint (a frame: a grasp point, a tool centre point) gets an explicit zero mass and inertia, and so
    does a root link without one when the body has a fixed base.

    The URDF specification makes a link without ``<inertial>`` massless; PyBullet instead gives it
    1 kg and a small inertia (and prints a ``b3Warning`` from C). Zero mass on a fixed joint is the
    same body as the frame merged into its parent (measured: a door swings identically with such a
    frame and without it), and the link keeps its name and index, so the planner and the simulator
    still find it. A link without ``<inertial>`` on a movable joint (or the root of a free body) cannot
    be massless in PyBullet; it is left alone and listed in ``unmassed``.

    Returns the original path when nothing needs changing, else a rewritten copy in the cache
    (relative mesh paths made absolute).
    """
    path = Path(path)
    root = ET.parse(path).getroot()
    on_fixed = {
        j.find("child").get("link")
        for j in root.findall("joint")
        if j.get("type") == "fixed" and j.find("child") is not None
    }
    children = {j.find("child").get("link") for j in root.findall("joint") if j.find("child") is not None}
    massless, unmassed = [], []
    for link in root.findall("link"):
        if link.find("inertial") is not None:
            continue
        name = link.get("name")
        is_root = name not in children
        if name in on_fixed or (is_root and fixed_base):
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "mass", value="0")
            ET.SubElement(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
            massless.append(name)
        else:
            unmassed.append(name)
    if not massless:
        return MassFix(path, (), tuple(unmassed))
    _absolute_meshes(root, path.parent)
    out = _cache_file(ET.tostring(root, encoding="unicode").encode(), f"{path.stem}+frames", cache_dir)
    return MassFix(out, tuple(massless), tuple(unmassed))


def compose_tool(
    arm: str | Path,
    tool: str | Path,
    parent_link: str,
    xyz=(0.0, 0.0, 0.0),
    rpy=(0.0, 0.0, 0.0),
    cache_dir: str | Path | None = None,
) -> Path:
    """One URDF of ``arm`` with ``tool``'s links fixed to ``parent_link`` at (xyz, rpy).

    The tool's root link becomes the child of a fixed joint ``<tool name>_mount``. Mesh paths are
    made absolute. The file is written atomically to ``cache_dir`` (default: ``$PLANBOOT_CACHE`` or
    the system temp directory) under a name that hashes its content, so every process of a run finds
    the same file and concurrent writers cannot clash.

    Raises :class:`UrdfError` if ``parent_link`` is not a link of the arm or a tool link or joint
    name is already used by the arm.
    """
    arm, tool = Path(arm), Path(tool)
    arm_urdf, tool_urdf = parse_urdf(arm), parse_urdf(tool)
    if parent_link not in arm_urdf.links:
        raise UrdfError(f"tool parent link {parent_link!r} is not a link of {arm.name}: {', '.join(arm_urdf.links)}")
    clash = sorted((set(arm_urdf.links) & set(tool_urdf.links)) | (set(arm_urdf.joints) & set(tool_urdf.joints)))
    if clash:
        raise UrdfError(f"tool {tool.name}: names {clash} are already used by {arm.name}")
    a = ET.parse(arm).getroot()
    t = ET.parse(tool).getroot()
    _absolute_meshes(a, arm.parent)
    _absolute_meshes(t, tool.parent)
    for el in t:
        if el.tag in ("link", "joint", "material"):
            a.append(el)
    mount = ET.SubElement(a, "joint", name=f"{tool_urdf.name}_mount", type="fixed")
    ET.SubElement(mount, "parent", link=parent_link)
    ET.SubElement(mount, "child", link=tool_urdf.root)
    ET.SubElement(mount, "origin", xyz=" ".join(repr(float(v)) for v in xyz), rpy=" ".join(repr(float(v)) for v in rpy))
    return _cache_file(ET.tostring(a, encoding="unicode").encode(), f"{arm.stem}+{tool.stem}", cache_dir)
