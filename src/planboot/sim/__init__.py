"""The engine seam and the gymnasium envs: ``engine`` (the ``Engine`` protocol and ``make_engine``),
``env`` (``PlanbootEnv``: observations [q_R, q_O], actions joint velocities in rad/s;
``StandardEnv``: gymnasium's normalised conventions), and one package per engine (``bullet``,
``mujoco``)."""
