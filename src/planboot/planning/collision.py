"""Collision checking of robot configurations in the planner's kinematics client.

:func:`make_validity_fn` builds a collision function ONCE, as a closure over precomputed self-collision
link pairs, obstacle ids and a margin, and hands it to any planner (OMPL callback, IK follower, path
re-check). :func:`check_path` re-checks a joint path densely by linear interpolation.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from planboot._bullet import pybullet as pb
from planboot.errors import ConfigError
from planboot.kinematics.robot import RobotModel

__all__ = ["ANY_LINK", "make_validity_fn", "check_path", "self_collision_pairs", "contact_words"]

#: Wildcard link index in ``allowed`` triples: "any link" of the robot or of the obstacle.
ANY_LINK = -2


def _arm_joints_above(robot: RobotModel, link: int) -> frozenset:
    """Arm joints on the chain from ``link`` to the base (joint index == child link index in PyBullet)."""
    arm = set(robot.joint_indices)
    out = set()
    while link >= 0:
        if link in arm:
            out.add(link)
        link = robot.link_parents[link]
    return frozenset(out)


def self_collision_pairs(robot: RobotModel, *, reference_q=None, margin: float = 0.0) -> list[tuple[int, int]]:
    """Link pairs of ``robot`` worth checking for self-collision.

    All pairs of links (base = -1 included) except those that

    * are adjacent (one is the other's parent),
    * cannot move relative to each other (the same arm joints lie between each and the base), or
    * are within ``margin`` of each other (or touching) at ``reference_q`` (default: the zero
      configuration clipped to the limits) -- the "always touching" pairs of a mesh model.

    The robot's joints are restored afterwards.
    """
    links = [-1] + sorted(robot.link_parents)
    above = {link: _arm_joints_above(robot, link) for link in links}
    q_ref = robot.home if reference_q is None else np.asarray(reference_q, dtype=float)
    q_saved = robot.get_q()
    robot.set_q(q_ref)
    pairs = []
    try:
        for a, b in itertools.combinations(links, 2):
            if robot.link_parents.get(b) == a or robot.link_parents.get(a) == b:
                continue
            if above[a] == above[b]:
                continue
            pts = pb.getClosestPoints(robot.body, robot.body, max(margin, 0.0), a, b, physicsClientId=robot.client)
            if pts:
                continue
            pairs.append((a, b))
    finally:
        robot.set_q(q_saved)
    return pairs


def make_validity_fn(
    client: int,
    robot: RobotModel,
    obstacles: Sequence[int],
    *,
    margin: float = 0.01,
    self_collision: bool = True,
    allowed: Iterable[tuple[int, int, int]] = (),
    reference_q=None,
) -> Callable[[np.ndarray], bool]:
    """Build ``is_valid(q) -> bool``: within joint limits and collision-free with clearance ``margin``.

    Parameters
    ----------
    client:
        The kinematics client holding ``robot`` and the obstacles (must be ``robot.client``).
    robot:
        The arm. ``is_valid`` SETS its joints to ``q`` (caller beware) and leaves them there.
    obstacles:
        Body ids in ``client`` to keep clear of. Only robot links whose pose depends on the arm joints
        are checked against them (a fixed base touching a table or mount would make every q invalid).
    margin:
        Required clearance (m): a configuration is invalid when any checked pair is closer than
        ``margin`` (``getClosestPoints(distance=margin)`` returns a point). ``margin=0`` means
        "not penetrating nor touching".
    self_collision:
        Check the link pairs of :func:`self_collision_pairs` (computed once here, at ``reference_q``,
        with the same margin).
    allowed:
        ``(robot_link, obstacle_body, obstacle_link)`` triples whose contact is ignored, e.g. the flange
        against a grasped handle. ``obstacle_link`` -1 is the obstacle's base; :data:`ANY_LINK` (-2) in
        either link position is a wildcard for "any link". ``obstacle_body == robot.body`` removes a
        self-collision pair (in either order).

    The returned function has attributes ``self_pairs``, ``obstacles``, ``margin`` and
    ``collisions(q)``, which lists the offending ``(robot_link, body, link, distance)`` contacts.
    """
    if client != robot.client:
        raise ConfigError("client", client, f"the robot's kinematics client {robot.client}")
    if margin < 0.0:
        raise ConfigError("margin", margin, "a clearance >= 0 in metres")
    obstacles = [int(b) for b in obstacles]
    if robot.body in obstacles:
        raise ConfigError("obstacles", robot.body, "obstacle bodies other than the robot itself")
    allowed = [tuple(int(v) for v in t) for t in allowed]
    for t in allowed:
        if len(t) != 3:
            raise ConfigError("allowed", t, "(robot_link, obstacle_body, obstacle_link) triples")

    def _is_allowed(robot_link: int, body: int, link: int) -> bool:
        for ra, bb, lb in allowed:
            if bb != body:
                continue
            if (ra == ANY_LINK or ra == robot_link) and (lb == ANY_LINK or lb == link):
                return True
            if body == robot.body and (ra == ANY_LINK or ra == link) and (lb == ANY_LINK or lb == robot_link):
                return True
        return False

    pairs: list[tuple[int, int]] = []
    if self_collision:
        pairs = [
            (a, b)
            for a, b in self_collision_pairs(robot, reference_q=reference_q, margin=margin)
            if not _is_allowed(a, robot.body, b)
        ]
    moving = frozenset(link for link in robot.link_parents if _arm_joints_above(robot, link))
    # Per obstacle: whether some `allowed` triple names it (only then filter each returned point).
    obstacle_filters = {b: any(bb == b for _, bb, _ in allowed) for b in obstacles}
    lower, upper = robot.lower.copy(), robot.upper.copy()
    body, cid = robot.body, robot.client
    closest = pb.getClosestPoints
    aabb = pb.getAABB
    pair_links = sorted({link for pair in pairs for link in pair})

    def _obstacle_hits(b):
        pts = closest(body, b, margin, physicsClientId=cid)
        hits = []
        for pt in pts:
            la, lb = pt[3], pt[4]
            if la not in moving:
                continue
            if obstacle_filters[b] and _is_allowed(la, b, lb):
                continue
            hits.append((la, b, lb, pt[8]))
        return hits

    def is_valid(q) -> bool:
        q = np.asarray(q, dtype=float)
        if q.shape != lower.shape or np.any(q < lower) or np.any(q > upper) or not np.all(np.isfinite(q)):
            return False
        robot.set_q(q)
        for b in obstacles:
            if _obstacle_hits(b):
                return False
        if pairs:
            # Cheap prefilter: only pairs whose axis-aligned boxes (grown by the margin) overlap can be
            # closer than the margin; this halves the cost of a check on the KUKA.
            boxes = {link: aabb(body, link, physicsClientId=cid) for link in pair_links}
            for a, c in pairs:
                (la, ha), (lc, hc) = boxes[a], boxes[c]
                if (
                    la[0] - margin > hc[0]
                    or lc[0] - margin > ha[0]
                    or la[1] - margin > hc[1]
                    or lc[1] - margin > ha[1]
                    or la[2] - margin > hc[2]
                    or lc[2] - margin > ha[2]
                ):
                    continue
                if closest(body, body, margin, a, c, physicsClientId=cid):
                    return False
        return True

    def collisions(q) -> list[tuple[int, int, int, float]]:
        """All contacts closer than the margin at ``q`` (for debugging and error messages)."""
        robot.set_q(np.asarray(q, dtype=float))
        out = []
        for b in obstacles:
            out.extend(_obstacle_hits(b))
        for a, c in pairs:
            pts = closest(body, body, margin, a, c, physicsClientId=cid)
            if pts:
                out.append((a, body, c, min(pt[8] for pt in pts)))
        return out

    def describe(q, limit: int = 3) -> str:
        """The contacts at ``q`` in words: ``robot link 'a' within 2.6 cm of 'drawer' link 'b'``."""
        hits = sorted(collisions(q), key=lambda h: h[3])
        words = [contact_words(cid, body, hit) for hit in hits[:limit]]
        more = f" and {len(hits) - limit} more" if len(hits) > limit else ""
        return "; ".join(words) + more if words else "no contact"

    is_valid.self_pairs = list(pairs)
    is_valid.obstacles = list(obstacles)
    is_valid.margin = margin
    is_valid.collisions = collisions
    is_valid.describe = describe
    return is_valid


def contact_words(client: int, robot_body: int, hit) -> str:
    """One contact ``(robot_link, body, link, distance)`` of ``collisions(q)`` in words:
    ``'lbr_iiwa_link_7' penetrates 'microwave' link 'door' by 1.2 cm`` (a negative distance) or
    ``'lbr_iiwa_link_5' is 0.4 cm from 'plane' link 'planeLink'`` (inside the clearance margin)."""
    a, b, c, d = hit
    verb = f"penetrates {{}} by {100 * -d:.1f} cm" if d < 0 else f"is {100 * d:.1f} cm from {{}}"
    other = (
        f"{_body_name(client, b)!r} link {_link_name(client, b, c)!r}"
        if b != robot_body
        else f"its own link {_link_name(client, b, c)!r}"
    )
    return f"{_link_name(client, robot_body, a)!r} " + verb.format(other)


def _body_name(client: int, body: int) -> str:
    return pb.getBodyInfo(body, physicsClientId=client)[1].decode()


def _link_name(client: int, body: int, link: int) -> str:
    if link == -1:
        return pb.getBodyInfo(body, physicsClientId=client)[0].decode()
    return pb.getJointInfo(body, link, physicsClientId=client)[12].decode()


def check_path(validity_fn: Callable[[np.ndarray], bool], path, resolution: float = 0.01) -> tuple[bool, int | None]:
    """Re-check a joint path densely by linear interpolation between its waypoints.

    Each segment ``path[i] -> path[i+1]`` is checked at ``ceil(max_j |dq_j| / resolution)`` evenly
    spaced states (so no joint moves more than ``resolution`` rad between checks), waypoints included.

    Returns
    -------
    (ok, first_bad_index)
        ``first_bad_index`` is ``i`` when the first invalid state is waypoint ``i`` or lies strictly
        inside segment ``i -> i+1``; ``None`` when the whole path is valid.
    """
    if resolution <= 0.0:
        raise ConfigError("resolution", resolution, "a positive joint step in radians")
    path = np.atleast_2d(np.asarray(path, dtype=float))
    if path.shape[0] == 0:
        return True, None
    if not validity_fn(path[0]):
        return False, 0
    for i in range(path.shape[0] - 1):
        a, b = path[i], path[i + 1]
        n = max(1, int(math.ceil(float(np.max(np.abs(b - a))) / resolution - 1e-9)))
        for k in range(1, n + 1):
            if not validity_fn(b if k == n else a + (b - a) * (k / n)):
                return False, (i + 1 if k == n else i)
    return True, None
