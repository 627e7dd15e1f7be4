"""planboot: bootstrapping motor skill learning with motion planning.

Algorithm 2 of the paper (``planboot.planning.demos``) plans a kinematic demonstration; Algorithm 1
(``planboot.experiments.ppb``) fits a policy to it and improves it by policy search.
"""

__version__ = "0.1.0"


def _register() -> None:
    try:
        from planboot.envs import register_envs
    except ImportError:  # pragma: no cover - gymnasium missing
        return
    register_envs()


_register()
