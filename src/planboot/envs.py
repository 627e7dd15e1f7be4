"""Gymnasium registration of the shipped tasks (no simulator is imported until an env is made).

Every id builds :func:`make_env` (``task=...``): ``sim.env.make_standard_env``, a
:class:`~planboot.sim.env.StandardEnv` (actions in [-1, 1], float32 observations in finite bounds,
``info["is_success"]``) around the task's :class:`~planboot.sim.env.PlanbootEnv` on its suite's
engine (``planboot.suites``). ``engine="bullet" | "mujoco"`` chooses the engine of
planboot's own tasks; the kitchen ids step FrankaKitchen-v1 itself (extra ``kitchen``: gymnasium-
robotics, imported only when one is made).
"""

ENV_IDS = {
    "planboot/DrawerOpen-v0": "drawer",
    "planboot/MicrowaveClose-v0": "microwave",
    "planboot/MicrowaveCloseNear-v0": "microwave-near",
    "planboot/TBall-v0": "tball",
    "planboot/DrawerOpenVaried-v0": "drawer-varied",
    "planboot/MicrowaveCloseVaried-v0": "microwave-varied",
    "planboot/TBallVaried-v0": "tball-varied",
    "planboot/KitchenMicrowave-v0": "kitchen-microwave",
    "planboot/KitchenSlideCabinet-v0": "kitchen-slide-cabinet",
    "planboot/KitchenHingeCabinet-v0": "kitchen-hinge-cabinet",
    "planboot/KitchenLightSwitch-v0": "kitchen-light-switch",
}

# Each task's n_steps (horizon x control_hz), gymnasium's max_episode_steps: written here because
# registering loads no task file (a kitchen task's would import gymnasium-robotics); tests check
# them against load_task. An env made with another ``task=`` should be given its own
# ``max_episode_steps``; its PlanbootEnv truncates at that task's n_steps whatever gymnasium's is.
EPISODE_STEPS = {
    "drawer": 300,
    "microwave": 300,
    "microwave-near": 300,
    "tball": 240,
    "drawer-varied": 300,
    "microwave-varied": 300,
    "tball-varied": 240,
    "kitchen-microwave": 50,
    "kitchen-slide-cabinet": 62,
    "kitchen-hinge-cabinet": 100,
    "kitchen-light-switch": 50,
}


def register_envs() -> None:
    """Register the shipped tasks with gymnasium (idempotent)."""
    import gymnasium as gym

    for env_id, task in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="planboot.envs:make_env",
                kwargs={"task": task},
                max_episode_steps=EPISODE_STEPS[task],
            )


def make_env(task="drawer", engine: str | None = None, render_mode: str | None = None, action_dtype="float32", **kw):
    """The entry point of every registered id: ``sim.env.make_standard_env`` of ``task`` (a spec, or a
    task's name or path) on its suite's engine (``planboot.suites.of(task).make_engine``); ``engine``
    overrides a planboot task's ``[sim] engine``."""
    # imported when an env is made, not by ``import planboot`` (which registers the ids): the task
    # code (tasks.spec) must load after a plugin registered before it (tests/test_plugins.py)
    from planboot import suites  # deferred: tasks.spec (see above)
    from planboot.sim.env import make_standard_env  # deferred: tasks.spec
    from planboot.tasks.spec import TaskSpec, load_task, with_engine  # deferred: tasks.spec

    spec = with_engine(task if isinstance(task, TaskSpec) else load_task(task), engine)
    return make_standard_env(
        spec, engine=suites.of(spec).make_engine, render_mode=render_mode, action_dtype=action_dtype, **kw
    )
