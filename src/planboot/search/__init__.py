"""Policy search: ``pi2cma`` (PI²-CMA, ask/tell over a parameter vector), ``npg`` (natural policy
gradient) and ``dapg`` (NPG plus the demonstration-augmented term). They know nothing of robots;
``planboot.register_search`` adds another parameter search."""
