"""Learning-curve plots (matplotlib is imported here only, never by the core modules)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np


def curves(rows: Iterable[dict], path: str | Path, title: str | None = None,
           labels: dict[str, str] | None = None) -> Path:
    """Normalised return vs iteration, mean ± standard error over seeds, one line per init
    (``labels`` names each init in the legend, e.g. ``{"planner": "planner → BC → DAPG"}``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    data: dict[str, dict[int, dict[int, float]]] = {}
    tasks = set()
    for r in rows:
        tasks.add(r["task"])
        data.setdefault(r["init"], {}).setdefault(r["iteration"], {})[r["seed"]] = r["normalized_return"]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    colors = {"planner": "tab:blue", "random": "tab:red", "demo": "tab:green"}
    for init in sorted(data):
        its = sorted(data[init])
        mean = np.array([np.mean(list(data[init][i].values())) for i in its])
        n = np.array([len(data[init][i]) for i in its])
        sd = np.array([np.std(list(data[init][i].values()), ddof=1) if len(data[init][i]) > 1 else 0.0 for i in its])
        se = sd / np.sqrt(n)
        c = colors.get(init)
        ax.plot(its, mean, label=f"{(labels or {}).get(init, init)} (n={n.max()})", color=c)
        ax.fill_between(its, mean - se, mean + se, alpha=0.25, color=c)
    ax.set_xlabel("iteration (policy updates)")
    ax.set_ylabel("normalised return  1 - R / R_idle")
    ax.set_title(title or f"{', '.join(sorted(tasks))}: normalised return, mean ± s.e. over seeds")
    ax.grid(alpha=0.3)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(loc="best")
    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
    return path
