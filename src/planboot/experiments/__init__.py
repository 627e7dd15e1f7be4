"""Algorithm 1 and the experiments around it.

``ppb`` (Algorithm 1: fit, then rollout and update), ``learners`` (policy classes wired to their
searches: the ``Learner`` protocol), ``rollouts`` (episodes, seeded generators, normalised return),
``runner`` (an experiment's arms x seeds into a run directory; with ``run_config``, ``jobs``,
``demo_prep``, ``progress`` and ``report``), ``executors`` (serial, process pool,
Ray), ``store`` (the run directory: rows, checkpoints, summaries), ``stats`` and ``plots``
(statistics and figures), ``reproduce`` (the paper's Figure 3), ``ablation``, ``render``, ``sb3``
(the Stable-Baselines3 baselines). The stable entry points are re-exported by ``planboot``.
"""
