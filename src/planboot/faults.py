"""When a free body's simulation has failed, whatever the engine: the one rule both engines apply.

A free body more than ``ESCAPE_DISTANCE`` (m) from its rest position, in any direction, has been
ejected by a failed simulation step: no task throws anything that far. Below the floor by more than
its own radius plus ``FLOOR_TOLERANCE`` (m), it has fallen through. (``sim.env`` ends the episode.)
"""

from __future__ import annotations

ESCAPE_DISTANCE = 50.0
FLOOR_TOLERANCE = 0.05


def free_body_escape(position, rest, radius: float) -> str | None:
    """What went wrong, or None, for a body whose centre is at ``position`` (three floats, the last
    read: this runs every env step, on Python floats) and rests at ``rest``."""
    x, y, z = position
    rx, ry, rz = rest
    d2 = (x - rx) ** 2 + (y - ry) ** 2 + (z - rz) ** 2
    if not d2 <= ESCAPE_DISTANCE**2:  # NaN too
        return f"the object was ejected ({d2**0.5:.3g} m from its rest position)"
    if z < -(radius + FLOOR_TOLERANCE):
        return f"the object fell through the floor (z = {z:.3g} m)"
    return None
