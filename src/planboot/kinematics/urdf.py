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


class UrdfError(TaskError):
    """A URDF file is missing, malformed or inconsistent."""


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


def _floats(text: str | None, n: int, default: float, where: str) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    try:
        v = np.array([float(x) for x in text.split()])
    except ValueError:
        raise UrdfError(f"{where}: got {text!r}; expected {n} numbers") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise UrdfError(f"{where}: got {text!r}; expected {n} finite numbers")
    return v


def parse_urdf(path: str | Path) -> Urdf:
    path = Path(path)
    if not path.is_file():
        raise UrdfError(f"URDF {str(path)!r} not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise UrdfError(f"URDF {str(path)!r}: malformed XML: {e}") from None
    if root.tag != "robot":
        raise UrdfError(f"URDF {str(path)!r}: root element is <{root.tag}>; expected <robot>")
    links = [l.get("name") for l in root.findall("link")]
    if not links or any(l is None for l in links):
        raise UrdfError(f"URDF {str(path)!r}: expected named <link> elements")
    urdf = Urdf(path=path, name=root.get("name", path.stem), links=links)
    for link in root.findall("link"):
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
        vel = 0.0
        if limit is not None and limit.get("velocity") is not None:
            vel = float(_floats(limit.get("velocity"), 1, 0.0, f"{where} velocity")[0])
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
            damping=float(dyn.get("damping", 0.0)) if dyn is not None else 0.0,
            friction=float(dyn.get("friction", 0.0)) if dyn is not None else 0.0,
            velocity=vel,
        )
    for j in urdf.joints.values():
        for l in (j.parent, j.child):
            if l not in urdf.links:
                raise UrdfError(f"URDF {path.name} joint {j.name!r}: link {l!r} is not defined")
    return urdf


def _absolute_meshes(root: ET.Element, base: Path) -> None:
    """Make relative mesh file names absolute (the composed file lives elsewhere)."""
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name and "://" not in name and not os.path.isabs(name):
            mesh.set("filename", str((base / name).resolve()))


def compose_tool(arm: str | Path, tool: str | Path, parent_link: str, xyz=(0.0, 0.0, 0.0),
                 rpy=(0.0, 0.0, 0.0), cache_dir: str | Path | None = None) -> Path:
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
    ET.SubElement(mount, "origin", xyz=" ".join(repr(float(v)) for v in xyz),
                  rpy=" ".join(repr(float(v)) for v in rpy))
    data = ET.tostring(a, encoding="unicode").encode()
    digest = hashlib.sha256(data).hexdigest()[:16]
    root_dir = Path(cache_dir or os.environ.get("PLANBOOT_CACHE") or Path(tempfile.gettempdir()) / "planboot")
    out = root_dir / f"{arm.stem}+{tool.stem}_{digest}.urdf"
    if not out.exists():
        root_dir.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=root_dir, prefix=f".{out.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, out)
    return out
