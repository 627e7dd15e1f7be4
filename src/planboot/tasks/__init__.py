"""Task files: the shipped tasks (``*.toml``, with their ``assets/``) and ``spec`` (``TaskSpec``,
loading and validation; ``planboot.load_task`` is the public entry point)."""
