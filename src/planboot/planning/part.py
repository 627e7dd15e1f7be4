"""The part to grasp and the tool that grasps it, as PyBullet's collision queries see them.

EstimateGrasp's surface grasp point (``planning.grasp``, ``object.grasp_point = "surface"``) needs
three things of the geometry, all answered here by ``getClosestPoints`` (with a tiny probe sphere
given as a collision shape, so nothing is added to the scene):

* :meth:`LinkGeometry.ray`: where a line first meets the part (sphere tracing: step along the ray by
  the probe's distance to the part until it touches), with the surface's outward normal there;
* :meth:`LinkGeometry.width`: how wide the part is along a direction through a point;
* :class:`ToolShape`: the tool's half-width about its axis at the tool point, and the fingers'
  opening (the gap between the two finger links, as held) with the line they close along.

Every point and direction is in the *link's own frame* (the grasp link's, or the ee link's), which
the part's geometry is rigid in: the answers do not depend on where the object or the arm is.

Units: metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LinkGeometry", "ToolShape", "PROBE_RADIUS", "MIN_OPENING", "HEAD", "N_SIDES", "side", "tool_shape"]

PROBE_RADIUS = 1e-4  # m: the probe sphere of the distance queries
MIN_OPENING = 0.005  # m: fingers held closer than this are shut (they push, they cannot straddle)
HEAD = (
    0.05  # m: the tool's head, whose width a pushing tool keeps clear of the part, ends this far behind the tool point
)
_REACH = 2.0  # m: rays start this far outside the point they aim through


def _pybullet():
    """PyBullet, imported when a query is first made (``planning.model`` names these classes, and
    a MuJoCo planner model needs no PyBullet)."""
    from planboot._bullet import pybullet  # heavy: the C extension

    return pybullet


def _matrix(quat) -> np.ndarray:
    return np.asarray(_pybullet().getMatrixFromQuaternion(quat), dtype=float).reshape(3, 3)


class LinkGeometry:
    """The collision geometry of ``links`` of ``body`` (in ``client``), queried in the frame of
    ``frame_link`` (a link index >= 0: its URDF link frame)."""

    def __init__(self, client: int, body: int, links, frame_link: int):
        self.client, self.body, self.frame_link = int(client), int(body), int(frame_link)
        self.links = [int(link) for link in links]
        p = _pybullet()
        self._probe = p.createCollisionShape(p.GEOM_SPHERE, radius=PROBE_RADIUS, physicsClientId=self.client)

    def _frame(self) -> tuple[np.ndarray, np.ndarray]:
        s = _pybullet().getLinkState(
            self.body, self.frame_link, computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.asarray(s[4], dtype=float), _matrix(s[5])

    def distance(self, point) -> tuple[float, np.ndarray, np.ndarray]:
        """From ``point`` (link frame) to the geometry: (distance, the nearest surface point, the
        surface's outward normal there), negative inside."""
        o, R = self._frame()
        x = o + R @ np.asarray(point, dtype=float)
        p = _pybullet()
        best = None
        for link in self.links:
            for pt in p.getClosestPoints(
                bodyA=-1,
                bodyB=self.body,
                distance=2 * _REACH + 1.0,
                linkIndexB=link,
                collisionShapeA=self._probe,
                collisionShapePositionA=x.tolist(),
                physicsClientId=self.client,
            ):
                if best is None or pt[8] < best[8]:
                    best = pt
        if best is None:
            return np.inf, np.full(3, np.nan), np.full(3, np.nan)
        normal = np.asarray(best[7], dtype=float)  # from the geometry towards the probe: outward
        return float(best[8]) + PROBE_RADIUS, R.T @ (np.asarray(best[6], dtype=float) - o), R.T @ normal

    def ray(self, start, direction, length: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Where the ray from ``start`` along the unit ``direction`` first meets the geometry within
        ``length``, and the outward normal there; None when it misses."""
        d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
        x, t = np.asarray(start, dtype=float).copy(), 0.0
        for _ in range(200):
            dist, point, normal = self.distance(x)
            if dist < 2e-5:
                return point, normal
            t += dist
            if t > length:
                return None
            x = np.asarray(start, dtype=float) + t * d
        return None

    def through(self, point, direction) -> tuple[np.ndarray, np.ndarray] | None:
        """Where a line along ``direction`` through ``point`` enters the geometry, coming from far
        behind ``point`` (the first surface the tool meets moving along ``direction``)."""
        d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
        return self.ray(np.asarray(point, dtype=float) - _REACH * d, d, 2 * _REACH)

    def width(self, point, direction) -> float | None:
        """The geometry's width along ``direction`` on the line through ``point``: from where the
        line enters it one way to where it enters it the other; None when the line misses."""
        a, b = self.through(point, direction), self.through(point, -np.asarray(direction, dtype=float))
        if a is None or b is None:
            return None
        return float(np.linalg.norm(a[0] - b[0]))


@dataclass(frozen=True)
class ToolShape:
    """The tool as the surface grasp needs it (:func:`tool_shape`).

    ``half_widths``: how far the tool's head reaches from its z axis towards each of
    :data:`N_SIDES` directions ``side(k)`` across it (its support function, m; a round flange's are
    all its radius); ``opening``: the gap between two held fingers (None without fingers);
    ``finger_axis``: the unit line they close along, in the ee-link frame (None without fingers)."""

    half_widths: np.ndarray
    opening: float | None = None
    finger_axis: np.ndarray | None = None

    @property
    def straddles(self) -> bool:
        """Fingers open wide enough to go around a part (otherwise the tool pushes)."""
        return self.opening is not None and self.opening >= MIN_OPENING

    @property
    def radius(self) -> float:
        return float(np.max(self.half_widths))

    @property
    def round(self) -> bool:
        """The head is about as wide every way (within 20 %): its roll does not matter to a push."""
        return float(np.min(self.half_widths)) > 0.8 * self.radius


N_SIDES = 16


def side(k: int) -> np.ndarray:
    """The ``k``-th direction across the tool's z axis, in the ee-link frame (``k`` · 22.5° from x)."""
    return np.array([np.cos(2 * np.pi * k / N_SIDES), np.sin(2 * np.pi * k / N_SIDES), 0.0])


def tool_shape(client: int, robot, tool_offset) -> ToolShape:
    """The tool of ``robot`` (a ``kinematics.robot.RobotModel``): its ee link and every link below
    it (fingers), at the configuration the robot is in. Its head is its geometry within
    :data:`HEAD` behind the tool point; ``half_widths[k]`` is how far the head reaches along
    ``side(k)``: 1 m minus the distance (``getClosestPoints``) from the head to a thin slab, as tall
    as the head and 2 m wide, held 1 m out along ``side(k)`` facing the axis. Fingers are two links
    below the ee link on movable joints: ``opening`` is the distance between them, ``finger_axis``
    the line between their nearest points."""
    p = _pybullet()
    below = [
        link
        for link in robot.link_parents
        if link != robot.ee_link and _descends(robot.link_parents, link, robot.ee_link)
    ]
    t = np.asarray(tool_offset, dtype=float)
    s = p.getLinkState(robot.body, robot.ee_link, computeForwardKinematics=True, physicsClientId=client)
    o, R = np.asarray(s[4], dtype=float), _matrix(s[5])
    thin = 0.001
    slab = p.createCollisionShape(p.GEOM_BOX, halfExtents=[thin, 1.0, HEAD / 2], physicsClientId=client)
    widths = []
    for k in range(N_SIDES):
        u = side(k)
        centre = t - np.array([0.0, 0.0, HEAD / 2]) + (1.0 + thin) * u
        yaw = 2 * np.pi * k / N_SIDES  # the slab's thin x along u, its z along the tool's
        q_local = np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])
        _, q_world = p.multiplyTransforms([0, 0, 0], s[5], [0, 0, 0], q_local.tolist())
        d = min(
            (
                pt[8]
                for link in [robot.ee_link, *below]
                for pt in p.getClosestPoints(
                    bodyA=-1,
                    bodyB=robot.body,
                    distance=2.0,
                    linkIndexB=link,
                    collisionShapeA=slab,
                    collisionShapePositionA=(o + R @ centre).tolist(),
                    collisionShapeOrientationA=q_world,
                    physicsClientId=client,
                )
            ),
            default=1.0,
        )
        widths.append(max(0.0, 1.0 - d))
    half_widths = np.array(widths)
    fingers = [
        link
        for link in below
        if p.getJointInfo(robot.body, link, physicsClientId=client)[2] in (p.JOINT_PRISMATIC, p.JOINT_REVOLUTE)
    ]
    if len(fingers) != 2:
        return ToolShape(half_widths)
    pts = p.getClosestPoints(robot.body, robot.body, 1.0, fingers[0], fingers[1], physicsClientId=client)
    if not pts:
        return ToolShape(half_widths)
    pt = min(pts, key=lambda q: q[8])
    line = R.T @ (np.asarray(pt[6], dtype=float) - np.asarray(pt[5], dtype=float))
    axis = line / np.linalg.norm(line) if np.linalg.norm(line) > 1e-9 else R.T @ np.asarray(pt[7], dtype=float)
    return ToolShape(half_widths, max(float(pt[8]), 0.0), axis)


def _descends(parents: dict, link: int, ancestor: int) -> bool:
    while link >= 0:
        link = parents[link]
        if link == ancestor:
            return True
    return False
