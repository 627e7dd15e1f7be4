"""The PyBullet engine (``[sim] engine = "bullet"``, the default): :class:`BulletEngine`."""

from planboot.sim.bullet.world import BulletEngine, World, WorldState

__all__ = ["BulletEngine", "World", "WorldState"]
