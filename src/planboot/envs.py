"""Gymnasium registration of the shipped tasks (no simulator is imported until an env is made)."""

ENV_IDS = {
    "planboot/DrawerOpen-v0": "drawer",
    "planboot/MicrowaveClose-v0": "microwave",
    "planboot/MicrowaveCloseNear-v0": "microwave-near",
    "planboot/TBall-v0": "tball",
}


def register_envs() -> None:
    """Register the shipped tasks with gymnasium (idempotent)."""
    import gymnasium as gym

    for env_id, task in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="planboot.sim.env:PlanbootEnv", kwargs={"task": task})
