"""Policy classes: ``dmp`` (dynamic movement primitives, batched over rollouts and joints) and
``mlp`` (a Gaussian MLP with behaviour cloning). They know nothing of engines or searches."""
