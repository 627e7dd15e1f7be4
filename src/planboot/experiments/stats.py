"""Statistics of a run's results, to the field's norms (Agarwal et al. 2021, *Deep reinforcement
learning at the edge of the statistical precipice*, and its library rliable).

Pure functions on results.csv rows (``store.COLUMNS``: one deterministic evaluation per
(task, init, seed, iteration)) or on arrays of per-seed scores. Any set of arms (inits) works:
``"planner"`` is the reference arm that every other arm is compared with.

What is computed, and by which library function:

- **final scores**: one normalised return per seed at an iteration (:func:`final_scores`);
- **interquartile mean** (the mean of the middle 50 % of the seeds' scores,
  ``rliable.metrics.aggregate_iqm``, i.e. ``scipy.stats.trim_mean(x, 0.25)``) with a **95 %
  percentile confidence interval from rliable's stratified bootstrap**
  (``rliable.library.get_interval_estimates``): with one task the strata are trivial, so it
  resamples the seeds with replacement (:func:`iqm_ci`);
- **probability of improvement** P(planner > arm) = P(X > Y) + ½ P(X = Y) over seeds
  (``rliable.metrics.probability_of_improvement``, the Mann-Whitney U statistic over n_x n_y),
  with its bootstrap CI from the same ``get_interval_estimates``, each arm resampled
  independently; the resamples are scored by :func:`improvement_fraction`, the same number
  without scipy's per-call overhead (:func:`probability_of_improvement`);
- **Welch's t-test** (``scipy.stats.ttest_ind(equal_var=False)``: t, its Welch-Satterthwaite df
  ``.df`` and the two-sided p) and the two-sided **Mann-Whitney U test**
  (``scipy.stats.mannwhitneyu``), planner against each other arm (:func:`compare_inits`);
- **samples to a normalised return of 0.8**: per seed the first ``episodes`` value (cumulative
  simulator episodes, the planner's demo executions included) whose evaluation reached it, how
  many seeds reached it, and the median over those that did (:func:`samples_to_threshold`);
- **success rate**: the fraction of seeds whose evaluation succeeded (the ``success`` column: a
  suite task's own criterion, else q_O within 10 % of the goal) (:func:`success_rate`);
- **mean ± standard error** over seeds (:func:`standard_error`: the sample standard deviation over
  √n), what every summary, ablation and curve reports;
- **a run's summary** (summary.json's ``arms``): all of the above per (task, arm) (:func:`summarise`).

**The bootstrap is deterministic.** rliable 1.2 draws its resampling indices from NumPy's *global*
legacy RNG (``np.random.choice`` in ``StratifiedBootstrap.update_indices``; its ``random_state``
argument only seeds arch's own generator, which those indices do not use). Every interval here is
therefore computed under :func:`_global_numpy_seed`: the global RNG is seeded with
:data:`BOOTSTRAP_SEED` for that one call and its previous state restored afterwards, so the same
scores give the same interval whatever was computed before, and no caller's random stream is
changed. (Not thread-safe: the global RNG is process-wide; planboot computes summaries in one thread.)

scipy and rliable are imported inside the functions, so that importing planboot stays light.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterable

import numpy as np

from planboot.registry import EVALUATION_ONLY

REFERENCE = "planner"  # the arm every other arm is compared with
BOOTSTRAP_REPS = 2000  # bootstrap resamples per interval (rliable's README uses 2000 for P(improvement))
BOOTSTRAP_SEED = 0  # NumPy global seed for each interval (see the module docstring)
CI_LEVEL = 0.95  # coverage of every confidence interval (percentile bootstrap)
THRESHOLD = 0.8  # the normalised return that "samples to threshold" counts to


def bootstrap_settings(reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED, level: float = CI_LEVEL) -> dict:
    """How the intervals were computed, for a summary to say so."""
    return {
        "ci_level": level,
        "bootstrap_reps": reps,
        "bootstrap_seed": seed,
        "interval": "percentile, rliable stratified bootstrap over seeds",
    }


# ------------------------------------------------------------------------------------------------
# Scores from rows
# ------------------------------------------------------------------------------------------------


def final_scores(rows: Iterable[dict], iteration: int, metric: str = "normalized_return") -> dict[str, np.ndarray]:
    """Per init, ``metric`` at ``iteration``: one value per seed, in seed order."""
    by: dict[str, dict[int, float]] = {}
    for r in rows:
        if r["iteration"] == iteration:
            by.setdefault(r["init"], {})[r["seed"]] = float(r[metric])
    return {init: np.array([v[s] for s in sorted(v)], dtype=float) for init, v in sorted(by.items())}


def standard_error(x) -> float:
    """The standard error of the mean of ``x``: the sample standard deviation (``ddof=1``) over
    ``sqrt(len(x))``; 0 for fewer than two values (no spread to measure)."""
    return float(np.std(x, ddof=1) / np.sqrt(len(x))) if len(x) > 1 else 0.0


def _mean(x) -> float:
    return float(np.mean(x)) if len(x) else float("nan")


def success_rate(rows: Iterable[dict], iteration: int) -> dict[str, float]:
    """Per init, the fraction of seeds whose evaluation at ``iteration`` succeeded (``success``)."""
    return {init: float(np.mean(v)) for init, v in final_scores(rows, iteration, "success").items() if len(v)}


def samples_to_threshold(
    rows: Iterable[dict],
    threshold: float = THRESHOLD,
    iteration: int | None = None,
    steps_per_episode: int | None = None,
) -> dict[str, dict]:
    """Per init: how many simulator episodes each seed spent before its evaluation first reached a
    normalised return of ``threshold`` (the ``episodes`` value of the first such row, in iteration
    order, up to ``iteration`` if given).

    Returns, per init, ``{"threshold", "seeds", "reached", "per_seed_episodes": {seed: episodes or
    None}, "median_episodes"}`` (the median over the seeds that reached it, None if none did) and,
    with ``steps_per_episode`` (the task's fixed horizon in control steps), ``"median_env_steps"``
    = ``median_episodes`` x ``steps_per_episode``.

    With ``iteration``, a seed whose rows stop before it without reaching the threshold (a run
    still under way) is not known to miss it: it is left out of ``seeds`` and
    ``per_seed_episodes`` and counted in ``"pending"``, as the final columns count only the seeds
    that reached the final iteration. A seed that reached the threshold before its rows stop counts.
    """
    by: dict[str, dict[int, list[dict]]] = {}
    for r in rows:
        if iteration is None or r["iteration"] <= iteration:
            by.setdefault(r["init"], {}).setdefault(r["seed"], []).append(r)
    out = {}
    for init, seeds in sorted(by.items()):
        first: dict[str, int | None] = {}
        pending = 0
        for seed in sorted(seeds):
            hit = [r for r in sorted(seeds[seed], key=lambda r: r["iteration"]) if r["normalized_return"] >= threshold]
            if not hit and iteration is not None and max(r["iteration"] for r in seeds[seed]) < iteration:
                pending += 1
                continue
            first[str(seed)] = int(hit[0]["episodes"]) if hit else None
        reached = [v for v in first.values() if v is not None]
        med = float(np.median(reached)) if reached else None
        out[init] = {
            "threshold": threshold,
            "seeds": len(first),
            "reached": len(reached),
            "per_seed_episodes": first,
            "median_episodes": med,
            "pending": pending,
        }
        if steps_per_episode is not None:
            out[init]["median_env_steps"] = None if med is None else med * steps_per_episode
    return out


SUCCESS_RATE = 0.8  # the success rate over seeds that "episodes to success" counts to


def episodes_to_success_rate(rows: Iterable[dict], rate: float = SUCCESS_RATE, iteration: int | None = None) -> dict:
    """Per init: the first iteration (up to ``iteration`` if given) at which the fraction of the
    arm's seeds whose evaluation succeeded (``success``) is at least ``rate``, counted over the
    iterations every seed of the arm has reached, and the episodes spent by then (the median over
    seeds of that row's ``episodes``): ``{"rate", "seeds", "iteration", "episodes"}``, the last two
    None where the arm never got there. The success counterpart of :func:`samples_to_threshold`
    (the paper's robot results are success rates)."""
    by: dict[str, dict[int, dict[int, dict]]] = {}
    for r in rows:
        if iteration is None or r["iteration"] <= iteration:
            by.setdefault(r["init"], {}).setdefault(r["iteration"], {})[r["seed"]] = r
    out = {}
    for init, its in sorted(by.items()):
        seeds = sorted({sd for per in its.values() for sd in per})
        hit = None
        for it in sorted(its):
            per = its[it]
            if len(per) < len(seeds):  # a seed has not reached this iteration yet
                break
            if np.mean([float(per[sd]["success"]) for sd in seeds]) >= rate - 1e-12:
                hit = it
                break
        out[init] = {
            "rate": rate,
            "seeds": len(seeds),
            "iteration": hit,
            "episodes": None if hit is None else float(np.median([its[hit][sd]["episodes"] for sd in seeds])),
        }
    return out


# ------------------------------------------------------------------------------------------------
# rliable: IQM and probability of improvement with bootstrap CIs
# ------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _global_numpy_seed(seed: int):
    """Seed NumPy's global legacy RNG (what rliable resamples with) for the block, then restore
    the state it had before."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def _rliable():
    """rliable's ``library`` and ``metrics`` modules (imported when first needed: they pull in arch,
    scipy and pandas). rliable 1.2 wants arch < 8, and arch 7.x does not import under pandas 3:
    constraints.txt pins pandas 2.3."""
    from rliable import library, metrics

    return library, metrics


def _column(x) -> np.ndarray:
    """Per-seed scores as rliable's (runs x tasks) matrix with one task."""
    return np.asarray(x, dtype=float).reshape(-1, 1)


def iqm(scores) -> float | None:
    """The interquartile mean of ``scores`` (``rliable.metrics.aggregate_iqm``: the 25 % trimmed
    mean, ``scipy.stats.trim_mean(x, 0.25)``); None for no scores."""
    if len(scores) == 0:
        return None
    _, metrics = _rliable()
    return float(metrics.aggregate_iqm(_column(scores)))


def iqm_ci(
    scores, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED, level: float = CI_LEVEL
) -> tuple[float, float | None, float | None] | None:
    """``(iqm, low, high)``: the IQM of ``scores`` and its ``level`` percentile interval from
    ``rliable.library.get_interval_estimates`` (stratified bootstrap over seeds, ``reps``
    resamples, NumPy's global RNG seeded with ``seed`` for the call and restored after it).

    When every score is the same (seeds that all end at 1.0, say) every resample is that array, so
    the interval is the point itself: returned without resampling. One score has no interval, since
    each of its resamples is that one seed again: ``(iqm, None, None)``. None for no scores.
    """
    x = _column(scores)
    if x.size == 0:
        return None
    library, metrics = _rliable()
    point = float(metrics.aggregate_iqm(x))
    if x.size == 1:
        return point, None, None
    if np.ptp(x) == 0:
        return point, point, point
    with _global_numpy_seed(seed):
        _, ci = library.get_interval_estimates(
            {"arm": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps, confidence_interval_size=level
        )
    lo, hi = np.asarray(ci["arm"], dtype=float).ravel()
    return point, float(lo), float(hi)


def _interval(estimate) -> list[float] | None:
    """The [low, high] of an :func:`iqm_ci` or :func:`probability_of_improvement` result for a
    summary; None where it has none (no scores, or one seed)."""
    return None if estimate is None or estimate[1] is None else list(estimate[1:])


def estimate_text(value, interval, digits: int = 3) -> str:
    """``"0.812 [0.790, 0.840]"``: a point estimate and its interval as the summaries print them;
    ``"0.947 (no CI: one seed)"`` where the interval is undefined, "–" without an estimate."""
    if value is None:
        return "–"
    if interval is None:
        return f"{value:.{digits}f} (no CI: one seed)"
    return f"{value:.{digits}f} [{interval[0]:.{digits}f}, {interval[1]:.{digits}f}]"


def improvement_fraction(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """``rliable.metrics.probability_of_improvement`` without scipy's per-call overhead: for each
    task (column) the fraction of (x, y) seed pairs with x > y, ties counted half — the
    Mann-Whitney U of x over n_x n_y, which is what rliable computes with ``scipy.stats.mannwhitneyu``
    — averaged over tasks. The same number (tested against rliable's on tied and untied scores);
    used for the bootstrap's resamples, where rliable's own costs 2-5 ms a call (scipy's input
    handling), i.e. 5-10 s for one interval of 2000 resamples."""
    x, y = np.asarray(scores_x, dtype=float), np.asarray(scores_y, dtype=float)
    above = (x[:, None, :] > y[None, :, :]).sum(axis=(0, 1))
    ties = (x[:, None, :] == y[None, :, :]).sum(axis=(0, 1))
    return float(np.mean((above + 0.5 * ties) / (x.shape[0] * y.shape[0])))


def probability_of_improvement(
    x, y, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED, level: float = CI_LEVEL
) -> tuple[float, float | None, float | None] | None:
    """``(p, low, high)``: P(X > Y) + ½ P(X = Y) for a seed of arm ``x`` against a seed of arm
    ``y`` (the point: ``rliable.metrics.probability_of_improvement``), and its ``level`` percentile
    interval from ``rliable.library.get_interval_estimates`` with the two arms resampled
    independently (rliable's ``StratifiedIndependentBootstrap``; ``reps`` resamples, NumPy's global
    RNG seeded with ``seed`` and restored), each resample scored by :func:`improvement_fraction`
    (rliable's metric, computed without scipy's overhead). 1 when every x is above every y, 0.5 for
    identical arms.

    When neither arm varies every resample is the same pair, so the interval is the point itself.
    An arm of one seed leaves no interval (its resamples are that seed again): ``(p, None, None)``.
    None if either arm has no scores.
    """
    a, b = _column(x), _column(y)
    if a.size == 0 or b.size == 0:
        return None
    library, metrics = _rliable()
    point = float(metrics.probability_of_improvement(a, b))
    if a.size == 1 or b.size == 1:
        return point, None, None
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return point, point, point
    with _global_numpy_seed(seed):
        _, ci = library.get_interval_estimates(
            {"pair": [a, b]},
            lambda u, v: np.array([improvement_fraction(u, v)]),
            reps=reps,
            confidence_interval_size=level,
        )
    lo, hi = np.asarray(ci["pair"], dtype=float).ravel()
    return point, float(lo), float(hi)


# ------------------------------------------------------------------------------------------------
# Hypothesis tests and the comparison of two arms
# ------------------------------------------------------------------------------------------------


def significance_tests(x, y) -> dict:
    """Two-sided Welch t-test (``scipy.stats.ttest_ind(equal_var=False)``: t, its
    Welch-Satterthwaite df from the result's ``.df``, p) and two-sided Mann-Whitney U test
    (``scipy.stats.mannwhitneyu``: U of ``x``, p) of ``x`` against ``y``.

    A test that is undefined is ``None`` with the reason in ``"note"``: fewer than two values in
    an arm (both tests), or no variance in either arm (Welch's t; the U test is still defined).
    """
    from scipy import stats as sps

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    out: dict = {}
    if len(x) < 2 or len(y) < 2:
        out.update(
            welch_t=None,
            welch_df=None,
            welch_p=None,
            mannwhitney_u=None,
            mannwhitney_p=None,
            note="fewer than two seeds in an arm",
        )
        return out
    if np.var(x, ddof=1) + np.var(y, ddof=1) > 0:
        t = sps.ttest_ind(x, y, equal_var=False)
        out.update(welch_t=_f(t.statistic), welch_df=_f(t.df), welch_p=_f(t.pvalue))
    else:
        out.update(welch_t=None, welch_df=None, welch_p=None, note="no variance in either arm")
    u = sps.mannwhitneyu(x, y, alternative="two-sided")
    out.update(mannwhitney_u=_f(u.statistic), mannwhitney_p=_f(u.pvalue))
    return out


ALPHA = 0.05  # the level of both two-sided tests in ``verdict``


def verdict(vs: dict, alpha: float = ALPHA) -> str:
    """A comparison (``compare_arms``'s entry: arm ``a`` against arm ``b``) in words, by the rule
    the docs hold every claim to: one arm is *better* when both two-sided tests (Welch and
    Mann-Whitney) give p < ``alpha`` or the P(a > b) interval excludes 0.5, at the seeds run; else
    the arm with the higher mean is *ahead, n.s.* (not significant at those seeds), or the two are
    *level* where their means agree to the three digits the tables print. Returns e.g.
    ``"planner better"``, ``"bc-ppo ahead, n.s."``, ``"level"``; "" where the comparison has no
    means (an arm with no final rows)."""
    a, b, ma, mb = vs.get("a"), vs.get("b"), vs.get("mean_a"), vs.get("mean_b")
    if ma is None or mb is None:
        return ""
    ci = vs.get("p_improvement_ci")
    welch, mw = vs.get("welch_p"), vs.get("mannwhitney_p")
    if ci is not None and (ci[0] > 0.5 or ci[1] < 0.5):
        return f"{a if ci[0] > 0.5 else b} better"
    if welch is not None and mw is not None and welch < alpha and mw < alpha:
        return f"{a if ma > mb else b} better"
    if round(ma, 3) == round(mb, 3):
        return "level"
    return f"{a if ma > mb else b} ahead, n.s."


def compare_inits(
    rows: Iterable[dict],
    iteration: int,
    a: str = REFERENCE,
    b: str = "random",
    reps: int = BOOTSTRAP_REPS,
    seed: int = BOOTSTRAP_SEED,
    level: float = CI_LEVEL,
) -> dict:
    """Init ``a`` against init ``b`` on the normalised return at ``iteration`` (one value per seed):
    the arms' sizes and means, :func:`significance_tests` (Welch t, Mann-Whitney U; undefined → None and a
    note) and :func:`probability_of_improvement` P(a > b) with its CI (``p_improvement``,
    ``p_improvement_ci`` = [low, high]; both None if an arm has no seeds, the CI None if an arm has
    one). See :func:`compare_arms` for ``a`` against every other arm."""
    scores = final_scores(rows, iteration)
    x, y = scores.get(a, np.empty(0)), scores.get(b, np.empty(0))
    out = {
        "iteration": iteration,
        "a": a,
        "b": b,
        "n_a": int(len(x)),
        "n_b": int(len(y)),
        "mean_a": _f(np.mean(x)) if len(x) else None,
        "mean_b": _f(np.mean(y)) if len(y) else None,
    }
    out.update(significance_tests(x, y))
    poi = probability_of_improvement(x, y, reps, seed, level)
    out.update(p_improvement=None if poi is None else poi[0], p_improvement_ci=_interval(poi))
    return out


def compare_arms(rows: Iterable[dict], iteration: int, reference: str = REFERENCE, **bootstrap) -> dict[str, dict]:
    """:func:`compare_inits` of ``reference`` against every other init in ``rows``, by init."""
    rows = list(rows)
    others = sorted({r["init"] for r in rows} - {reference})
    return {b: compare_inits(rows, iteration, reference, b, **bootstrap) for b in others}


# ------------------------------------------------------------------------------------------------
# One arm's summary, and a run's
# ------------------------------------------------------------------------------------------------


def arm_statistics(
    rows: Iterable[dict],
    init: str,
    iteration: int,
    reference: str = REFERENCE,
    steps_per_episode: int | None = None,
    threshold: float = THRESHOLD,
    reps: int = BOOTSTRAP_REPS,
    seed: int = BOOTSTRAP_SEED,
    level: float = CI_LEVEL,
) -> dict:
    """What a summary adds for arm ``init`` of one task's ``rows`` at its final ``iteration``:

    - ``final_iqm`` and ``final_iqm_ci`` ([low, high], None for one seed): :func:`iqm_ci` of the
      normalised return;
    - ``vs_planner`` (only for an arm other than ``reference``, when the task has ``reference``
      rows): :func:`compare_inits` of ``reference`` against this arm, P(reference > arm) included;
    - ``samples_to_threshold``: :func:`samples_to_threshold` of this arm up to ``iteration``;
    - ``statistics``: :func:`bootstrap_settings` (CI level, bootstrap reps and seed).

    (The success rate is the summary's ``final_success_rate``, :func:`success_rate`.)
    """
    rows = list(rows)
    scores = final_scores(rows, iteration).get(init, np.empty(0))
    est = iqm_ci(scores, reps, seed, level)
    out = {"final_iqm": None if est is None else est[0], "final_iqm_ci": _interval(est)}
    if init != reference and init not in EVALUATION_ONLY and any(r["init"] == reference for r in rows):
        out["vs_planner"] = compare_inits(rows, iteration, reference, init, reps, seed, level)
    mine = [r for r in rows if r["init"] == init]
    out["samples_to_threshold"] = samples_to_threshold(mine, threshold, iteration, steps_per_episode).get(
        init,
        {
            "threshold": threshold,
            "seeds": 0,
            "reached": 0,
            "per_seed_episodes": {},
            "median_episodes": None,
            "pending": 0,
        },
    )
    out["statistics"] = bootstrap_settings(reps, seed, level)
    return out


def summarise(
    rows: Iterable[dict],
    iteration_final: int | None = None,
    methods: dict[str, str] | None = None,
    steps_per_episode: dict[str, int] | int | None = None,
) -> dict:
    """Per (task, init): iteration-0 and final normalised return, mean ± standard error over seeds
    (:func:`standard_error`),
    where the object ended at the final iteration (mean over seeds) and the success rate there;
    and the statistics of :func:`arm_statistics` at the final iteration: the IQM
    with its bootstrap CI, the planner against this arm (P(planner > arm) with its CI, Welch t,
    Mann-Whitney U) and the episodes each seed took to a normalised return of 0.8.
    ``methods`` maps an init to what the arm is (``"planner → BC → DAPG"``); ``steps_per_episode``
    (a task's fixed horizon in control steps, or a dict of them by task) adds env steps to the
    samples-to-0.8 counts."""
    rows = list(rows)
    by: dict[tuple[str, str], dict[int, dict[int, dict]]] = {}
    per_task: dict[str, list[dict]] = {}
    for r in rows:
        by.setdefault((r["task"], r["init"]), {}).setdefault(r["seed"], {})[r["iteration"]] = r
        per_task.setdefault(r["task"], []).append(r)
    out = {}
    for (task, init), seeds in sorted(by.items()):
        # in seed order, whatever order the rows came in (workers append in any order): the same sums
        seeds = {k: seeds[k] for k in sorted(seeds)}
        last = iteration_final if iteration_final is not None else max(max(s) for s in seeds.values())
        if init in EVALUATION_ONLY:  # an arm with no search (replan): its one row is its final
            last = 0
        first = [s[0]["normalized_return"] for s in seeds.values() if 0 in s]
        final = [s[last]["normalized_return"] for s in seeds.values() if last in s]
        obj = [s[last]["object_final"] for s in seeds.values() if last in s]
        obj0 = [s[0]["object_final"] for s in seeds.values() if 0 in s]
        tee0 = [s[0]["left_tee"] for s in seeds.values() if 0 in s and s[0].get("left_tee") is not None]
        tee = [s[last]["left_tee"] for s in seeds.values() if last in s and s[last].get("left_tee") is not None]
        out[f"{task}/{init}"] = {
            "task": task,
            "init": init,
            "method": (methods or {}).get(init, init),
            "seeds": len(seeds),
            "final_iteration": last,
            "iteration0_mean": _mean(first),
            "iteration0_se": standard_error(first),
            "final_mean": _mean(final),
            "final_se": standard_error(final),
            "n_final": len(final),
            "iteration0_object_mean": _mean(obj0),
            "final_object_mean": _mean(obj),
            "iteration0_left_tee_rate": _mean([float(v) for v in tee0]) if tee0 else None,
            "final_left_tee_rate": _mean([float(v) for v in tee]) if tee else None,
            "final_success_rate": _mean([float(s[last]["success"]) for s in seeds.values() if last in s]),
        }
        steps = steps_per_episode.get(task) if isinstance(steps_per_episode, dict) else steps_per_episode
        out[f"{task}/{init}"].update(arm_statistics(per_task[task], init, last, steps_per_episode=steps))
    return out


def _f(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None
