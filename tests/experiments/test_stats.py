"""The statistics of the summaries (experiments.stats): IQM with stratified-bootstrap CIs and the
probability of improvement from rliable, Welch and Mann-Whitney from scipy, samples to a normalised
return of 0.8, the success rate; and the tables that show them for any set of arms."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import sem, trim_mean
from scipy.stats import t as student

from planboot.experiments import stats
from planboot.experiments.ablation import _summary as ablation_summary
from planboot.experiments.plots import mean_se
from planboot.experiments.reproduce import summary_markdown
from planboot.experiments.runner import format_summary


def _row(
    init: str,
    seed: int,
    iteration: int,
    value: float,
    episodes: int | None = None,
    success: bool = False,
    task: str = "drawer",
) -> dict:
    return {
        "task": task,
        "init": init,
        "seed": seed,
        "iteration": iteration,
        "episodes": 11 * iteration + 1 if episodes is None else episodes,
        "return": -100.0 * (1 - value),
        "normalized_return": value,
        "success": success,
        "object_final": 0.1 * value,
        "left_tee": None,
    }


# three arms, 4 seeds, iterations 0..2; the planner's final scores all above the others'
FINAL = {"planner": [0.9, 0.85, 0.95, 0.7], "random": [0.1, 0.3, 0.0, 0.2], "ppo": [0.5, 0.6, 0.4, 0.8]}


def _three_arms() -> list[dict]:
    rows = []
    for init, finals in FINAL.items():
        for seed, v in enumerate(finals):
            for it in range(3):
                value = v * it / 2
                rows.append(_row(init, seed, it, value, success=value > 0.75))
    return rows


# ------------------------------------------------------------------ IQM and its CI


def test_iqm_is_the_25_percent_trimmed_mean():
    x = np.array([0.3, 0.9, 0.1, 0.5, 0.7, 0.2, 0.8, 0.6])  # n = 8: the middle four are 0.3, 0.5, 0.6, 0.7
    assert stats.iqm(x) == pytest.approx(trim_mean(x, 0.25), rel=1e-12)
    assert stats.iqm(x) == pytest.approx((0.3 + 0.5 + 0.6 + 0.7) / 4, rel=1e-12)
    assert stats.iqm([]) is None


def test_iqm_ci_contains_the_estimate_is_deterministic_and_leaves_numpys_global_rng_alone():
    x = np.array([0.3, 0.9, 0.1, 0.5, 0.7, 0.2, 0.8, 0.6])
    np.random.seed(123)
    expected_next = np.random.random(3)
    np.random.seed(123)
    first = stats.iqm_ci(x)
    assert np.array_equal(np.random.random(3), expected_next)  # the caller's global stream is untouched
    second = stats.iqm_ci(x)
    assert first == second  # same scores, same interval, whatever ran before
    point, lo, hi = first
    assert point == pytest.approx(0.525, rel=1e-12)
    assert x.min() <= lo < point < hi <= x.max()
    assert hi - lo > 0.2  # eight spread seeds: a wide interval, not a degenerate one
    # another bootstrap seed draws other resamples (the interval moves a little, the point does not)
    other = stats.iqm_ci(x, seed=1)
    assert other[0] == point and other != first
    # no spread: every resample is the same array, so the interval is the point; one seed: none
    assert stats.iqm_ci([0.2, 0.2]) == (0.2, 0.2, 0.2)
    assert stats.iqm_ci([0.4]) == (0.4, None, None)
    assert stats.iqm_ci([]) is None


# ------------------------------------------------------------------ probability of improvement


def test_probability_of_improvement():
    a, b = np.array([0.8, 0.9, 0.85, 0.95]), np.array([0.1, 0.2, 0.0, 0.3])
    assert stats.probability_of_improvement(a, b) == (1.0, 1.0, 1.0)  # every resample fully separated too
    assert stats.probability_of_improvement(b, a) == (0.0, 0.0, 0.0)
    p, lo, hi = stats.probability_of_improvement(a, a)
    assert p == 0.5 and lo < 0.5 < hi  # identical arms; resampled independently they differ either way
    # ties count half: x = 2 ties y = 2; pairs above: (2, 2) ½, (3, ·) 2, (4, ·) 2 → 4.5 of 8
    p, lo, hi = stats.probability_of_improvement([1.0, 2.0, 3.0, 4.0], [2.0, 2.5])
    assert p == pytest.approx(4.5 / 8, rel=1e-12) and 0.0 <= lo <= p <= hi <= 1.0
    assert stats.probability_of_improvement([1.0, 2.0, 3.0, 4.0], [2.0, 2.5]) == (p, lo, hi)
    assert stats.probability_of_improvement([], b) is None
    # an arm of one seed: the point (rliable's), no interval
    assert stats.probability_of_improvement(a, [0.9]) == (0.375, None, None)  # 0.95 above, 0.9 tied: 1.5 of 4
    assert stats.probability_of_improvement([0.9], b) == (1.0, None, None)


def test_the_resamples_are_scored_with_rliables_probability_of_improvement():
    """The bootstrap scores its resamples with stats.improvement_fraction (rliable's metric without
    scipy's per-call cost): the same number as rliable's, so the same interval as rliable's own."""
    _, metrics = stats._rliable()
    rng = np.random.default_rng(7)
    for n_x, n_y in [(3, 3), (4, 7), (20, 20)]:
        for _ in range(20):
            x = rng.integers(0, 4, (n_x, 1)).astype(float) / 4  # many ties
            y = rng.integers(0, 4, (n_y, 1)).astype(float) / 4
            assert stats.improvement_fraction(x, y) == metrics.probability_of_improvement(x, y)
            x, y = rng.random((n_x, 1)), rng.random((n_y, 1))
            assert stats.improvement_fraction(x, y) == metrics.probability_of_improvement(x, y)
    library, _ = stats._rliable()
    x, y = np.array([[0.3], [0.5], [0.5], [0.9]]), np.array([[0.2], [0.5], [0.6]])
    with stats._global_numpy_seed(stats.BOOTSTRAP_SEED):
        _, ci = library.get_interval_estimates({"p": [x, y]}, metrics.probability_of_improvement, reps=200)
    assert stats.probability_of_improvement(x, y, reps=200)[1:] == tuple(ci["p"].ravel())


# ------------------------------------------------------------------ Welch and Mann-Whitney


def test_welch_and_mann_whitney_match_a_hand_computation():
    a = [0.8, 0.9, 0.7, 0.85]
    b = [0.1, 0.0, 0.2]
    rows = [_row("planner", i, 5, v) for i, v in enumerate(a)] + [_row("random", i, 5, v) for i, v in enumerate(b)]
    rows += [_row("random", 0, 4, 99.0)]  # another iteration
    t = stats.compare_inits(rows, 5)
    ma, mb = sum(a) / 4, sum(b) / 3
    va = sum((x - ma) ** 2 for x in a) / 3
    vb = sum((x - mb) ** 2 for x in b) / 2
    se = math.sqrt(va / 4 + vb / 3)
    df = (va / 4 + vb / 3) ** 2 / ((va / 4) ** 2 / 3 + (vb / 3) ** 2 / 2)  # Welch-Satterthwaite
    assert t["welch_t"] == pytest.approx((ma - mb) / se, rel=1e-12)
    assert t["welch_df"] == pytest.approx(df, rel=1e-12)
    assert t["welch_p"] == pytest.approx(2 * student.sf((ma - mb) / se, df), rel=1e-9)
    # every planner seed above every random seed: U = 4 * 3 = 12, exact two-sided p = 2 / C(7, 3)
    assert t["mannwhitney_u"] == 12.0
    assert t["mannwhitney_p"] == pytest.approx(2 / 35, rel=1e-12)
    assert (t["n_a"], t["n_b"], t["mean_a"], t["mean_b"]) == (4, 3, pytest.approx(ma), pytest.approx(mb))
    assert t["p_improvement"] == 1.0 and t["p_improvement_ci"] == [1.0, 1.0]
    # undefined tests say why instead of returning NaN
    flat = [_row(i, s, 0, 0.5) for i in ("planner", "random") for s in (0, 1)]
    z = stats.compare_inits(flat, 0)
    assert z["welch_t"] is None and z["note"] == "no variance in either arm" and z["mannwhitney_p"] == 1.0
    assert z["p_improvement"] == 0.5
    one = stats.compare_inits(rows[:1] + rows[4:5], 5)
    assert one["welch_p"] is None and one["mannwhitney_p"] is None and "fewer than two" in one["note"]
    from planboot.experiments import reproduce

    assert reproduce.compare_inits is stats.compare_inits  # its old home still works


def test_compare_arms_compares_the_planner_with_every_other_arm():
    c = stats.compare_arms(_three_arms(), 2)
    assert sorted(c) == ["ppo", "random"]
    assert c["random"]["p_improvement"] == 1.0  # every planner seed above every random seed
    # planner 0.7, 0.85, 0.9, 0.95 against ppo 0.4, 0.5, 0.6, 0.8: 15 of 16 pairs above
    assert c["ppo"]["p_improvement"] == pytest.approx(15 / 16, rel=1e-12) and c["ppo"]["n_b"] == 4
    lo, hi = c["ppo"]["p_improvement_ci"]
    assert lo < 15 / 16 <= hi <= 1.0


# ------------------------------------------------------------------ samples to 0.8, success


def test_samples_to_threshold_counts_the_first_episodes_at_or_above_it():
    rows = []
    # seed 0 reaches 0.8 at iteration 2 (25 episodes); seed 1 at iteration 1 (15) and then drops back
    # below (the first time counts); seed 2 never does
    for seed, values in enumerate([(0.1, 0.5, 0.8, 0.9), (0.2, 0.85, 0.7, 0.9), (0.0, 0.1, 0.2, 0.79)]):
        rows += [_row("planner", seed, it, v, episodes=5 + 10 * it) for it, v in enumerate(values)]
    rows += [_row("random", s, it, 0.1 * it, episodes=1 + 11 * it) for s in (0, 1) for it in range(4)]
    s = stats.samples_to_threshold(rows, steps_per_episode=100)
    p = s["planner"]
    assert p["per_seed_episodes"] == {"0": 25, "1": 15, "2": None}
    assert (p["seeds"], p["reached"], p["median_episodes"], p["median_env_steps"]) == (3, 2, 20.0, 2000.0)
    assert s["random"]["reached"] == 0 and s["random"]["median_episodes"] is None  # not reached: said so
    assert s["random"]["median_env_steps"] is None
    # only up to iteration 1: seed 0 has not reached it yet
    early = stats.samples_to_threshold(rows, iteration=1)["planner"]
    assert early["per_seed_episodes"] == {"0": None, "1": 15, "2": None} and early["median_episodes"] == 15.0
    assert "median_env_steps" not in early
    assert stats.samples_to_threshold(rows, threshold=0.95)["planner"]["reached"] == 0
    # runs under way, to iteration 3: seed 3 stopped at iteration 1 below it (not known to miss it:
    # pending, left out), seed 4 reached it at iteration 1 and stopped there (known: counted)
    rows += [_row("planner", 3, it, v, episodes=5 + 10 * it) for it, v in enumerate((0.1, 0.5))]
    rows += [_row("planner", 4, it, v, episodes=5 + 10 * it) for it, v in enumerate((0.3, 0.81))]
    late = stats.samples_to_threshold(rows, iteration=3)["planner"]
    assert late["per_seed_episodes"] == {"0": 25, "1": 15, "2": None, "4": 15}
    assert (late["seeds"], late["reached"], late["pending"], late["median_episodes"]) == (4, 3, 1, 15.0)
    assert stats.samples_to_threshold(rows)["planner"]["pending"] == 0  # without an iteration: every seed as it stands


def test_success_rate_is_the_fraction_of_seeds():
    rows = [_row("planner", s, 3, 0.9, success=s != 1) for s in range(3)] + [_row("sac", 0, 3, 0.1)]
    rows += [_row("planner", s, 2, 0.9, success=False) for s in range(3)]
    assert stats.success_rate(rows, 3) == {"planner": pytest.approx(2 / 3, rel=1e-12), "sac": 0.0}


def test_episodes_to_success_rate_is_the_first_iteration_where_enough_seeds_succeed():
    # 5 seeds; successes per iteration 0..3: 1, 3, 4, 5 of 5 -> 80 % first at iteration 2
    succ = {0: (0,), 1: (0, 1, 2), 2: (0, 1, 2, 3), 3: (0, 1, 2, 3, 4)}
    rows = [
        _row("expert", sd, it, 0.5, episodes=1 + 11 * it + sd, success=sd in succ[it])
        for sd in range(5)
        for it in range(4)
    ]
    rows += [_row("random", sd, it, 0.1, success=sd == 0) for sd in range(5) for it in range(4)]
    e = stats.episodes_to_success_rate(rows)
    assert e["expert"] == {"rate": 0.8, "seeds": 5, "iteration": 2, "episodes": 25.0}  # median of 23..27
    assert e["random"]["iteration"] is None and e["random"]["episodes"] is None  # 1 of 5: never
    assert stats.episodes_to_success_rate(rows, rate=1.0)["expert"]["iteration"] == 3
    assert stats.episodes_to_success_rate(rows, iteration=1)["expert"]["iteration"] is None
    # an iteration some seed has not reached yet is not counted (a run under way)
    partial = [r for r in rows if not (r["init"] == "expert" and r["seed"] == 4 and r["iteration"] >= 2)]
    assert stats.episodes_to_success_rate(partial)["expert"]["iteration"] is None


# ------------------------------------------------------------------ the summaries


def test_one_standard_error_behind_the_summary_the_ablation_and_the_curves():
    """The sample standard deviation over sqrt(n) (scipy's sem), 0 without spread to measure; the
    summary's, an ablation level's and a curve's s.e. are all that number."""
    x = [0.2, 0.5, 0.9, 0.4]
    assert stats.standard_error(x) == pytest.approx(sem(x), rel=1e-12)
    assert stats.standard_error(x) == pytest.approx(0.1471960, abs=1e-7)
    assert stats.standard_error([0.7]) == 0.0 and stats.standard_error([]) == 0.0
    assert stats.standard_error(np.array(x)) == stats.standard_error(x)
    rows = [
        {
            "task": "drawer",
            "init": "demo",
            "seed": s,
            "iteration": 0,
            "normalized_return": v,
            "object_final": v,
            "success": False,
            "episodes": 1,
        }
        for s, v in enumerate(x)
    ]
    assert stats.summarise(rows)["drawer/demo"]["final_se"] == stats.standard_error(x)
    level = [{"level": 0.0, "planned": True, "iteration0": v, "final": v, "object0": v, "object_final": v} for v in x]
    assert ablation_summary(level, [0.0], 1)["levels"][0]["final_se"] == stats.standard_error(x)
    _, _, se, _ = mean_se({0: dict(enumerate(x)), 1: {0: 1.0}})
    assert list(se) == [stats.standard_error(x), 0.0]


def test_summarise_adds_the_statistics_to_every_arm_deterministically():
    rows = _three_arms()
    s = stats.summarise(rows, iteration_final=2, steps_per_episode=50)
    assert sorted(s) == ["drawer/planner", "drawer/ppo", "drawer/random"]
    for init, finals in FINAL.items():
        arm = s[f"drawer/{init}"]
        assert arm["final_iqm"] == pytest.approx(trim_mean(finals, 0.25), rel=1e-12)
        lo, hi = arm["final_iqm_ci"]
        assert min(finals) <= lo <= arm["final_iqm"] <= hi <= max(finals)
        assert arm["statistics"] == {
            "ci_level": 0.95,
            "bootstrap_reps": 2000,
            "bootstrap_seed": 0,
            "interval": "percentile, rliable stratified bootstrap over seeds",
        }
    assert "vs_planner" not in s["drawer/planner"]
    assert s["drawer/random"]["vs_planner"]["p_improvement"] == 1.0
    assert s["drawer/ppo"]["vs_planner"]["p_improvement"] == pytest.approx(15 / 16, rel=1e-12)
    assert s["drawer/ppo"]["vs_planner"]["welch_df"] > 0
    # samples to 0.8: planner seeds 0, 1 and 2 reach it at iteration 2 (23 episodes), ppo only seed 3 (0.8)
    st = s["drawer/planner"]["samples_to_threshold"]
    assert (st["reached"], st["median_episodes"], st["median_env_steps"]) == (3, 23.0, 1150.0)
    assert s["drawer/ppo"]["samples_to_threshold"]["reached"] == 1
    assert s["drawer/random"]["samples_to_threshold"]["median_episodes"] is None
    assert s["drawer/planner"]["final_success_rate"] == 0.75  # 0.9, 0.85, 0.95 above 0.75; 0.7 not
    # the same rows give the same summary.json bytes
    a = json.dumps(s, sort_keys=True, allow_nan=False)
    assert a == json.dumps(
        stats.summarise(list(reversed(rows)), iteration_final=2, steps_per_episode=50), sort_keys=True, allow_nan=False
    )


def test_summary_markdown_lists_every_arm_and_says_what_the_columns_are():
    rows = _three_arms()
    arms = stats.summarise(
        rows, iteration_final=2, methods={"planner": "planner → LWR → PI²-CMA"}, steps_per_episode=50
    )
    summary = {
        "tasks": {
            "drawer": {
                "methods": {"planner": "planner → LWR → PI²-CMA", "random": "random → PI²-CMA"},
                "inits": ["planner", "random", "ppo"],
                "arms": arms,
                "final_test": stats.compare_inits(rows, 2),
            }
        },
        "statistics": {**stats.bootstrap_settings(), "threshold": 0.8, "reference": "planner"},
        "failed": [],
    }
    md = summary_markdown(summary)
    table = [line for line in md.splitlines() if line.startswith("| drawer |")]
    assert [line.split(" | ")[1] for line in table] == ["planner → LWR → PI²-CMA", "random", "ppo"]
    assert "2000 resamples" in md and "95%" in md and "P(planner > arm) [95% CI]" in md and "samples to 0.8" in md
    ppo = table[2].split(" | ")
    assert ppo[2] == "4" and ppo[8] == "1/4: 23 episodes (1.15k steps)"
    vs = arms["drawer/ppo"]["vs_planner"]
    assert ppo[9] == f"0.94 [{vs['p_improvement_ci'][0]:.2f}, {vs['p_improvement_ci'][1]:.2f}]"
    assert ppo[10] == f"{vs['welch_t']:.2f} ({vs['welch_df']:.1f}), p = {vs['welch_p']:.2g}"
    assert ppo[11] == f"{vs['mannwhitney_u']:.1f}, p = {vs['mannwhitney_p']:.2g} |"
    assert table[1].split(" | ")[8] == "0/4: not reached" and table[1].split(" | ")[9].startswith("1.00 [1.00, 1.00]")
    assert table[0].split(" | ")[9] == ""  # the planner is not compared with itself
    iqm = ppo[5]
    assert iqm.startswith(f"{arms['drawer/ppo']['final_iqm']:.3f} [")


def test_format_summary_has_an_iqm_column():
    s = stats.summarise(_three_arms(), iteration_final=2)
    text = format_summary(s)
    head, *lines = text.splitlines()
    assert "IQM [95% CI]" in head
    lo, hi = s["drawer/ppo"]["final_iqm_ci"]
    ppo = next(line for line in lines if line.startswith("drawer     ppo"))
    assert f"{s['drawer/ppo']['final_iqm']:.3f} [{lo:.3f}, {hi:.3f}]" in ppo


def test_an_arm_of_one_seed_shows_its_estimates_without_an_interval():
    """A bootstrap of one seed only returns that seed: the summaries print its IQM and P(planner >
    arm) with "no CI", not a zero-width interval that reads as certainty."""
    rows = [r for r in _three_arms() if r["init"] != "ppo" or r["seed"] == 0]
    s = stats.summarise(rows, iteration_final=2, steps_per_episode=50)
    ppo = s["drawer/ppo"]
    assert ppo["seeds"] == 1 and ppo["final_iqm_ci"] is None and ppo["vs_planner"]["p_improvement_ci"] is None
    assert ppo["final_iqm"] == pytest.approx(FINAL["ppo"][0]) and ppo["vs_planner"]["p_improvement"] is not None
    assert s["drawer/planner"]["final_iqm_ci"] is not None  # the other arms keep theirs
    line = next(line for line in format_summary(s).splitlines() if line.startswith("drawer     ppo"))
    assert f"{ppo['final_iqm']:.3f} (no CI: one seed)" in line
    summary = {
        "tasks": {
            "drawer": {
                "methods": {},
                "inits": ["planner", "random", "ppo"],
                "arms": s,
                "final_test": stats.compare_inits(rows, 2),
            }
        },
        "statistics": {**stats.bootstrap_settings(), "threshold": 0.8, "reference": "planner"},
        "failed": [],
    }
    cells = next(line for line in summary_markdown(summary).splitlines() if line.startswith("| drawer | ppo")).split(
        " | "
    )
    assert cells[5] == f"{ppo['final_iqm']:.3f} (no CI: one seed)"
    assert cells[9] == f"{ppo['vs_planner']['p_improvement']:.2f} (no CI: one seed)"


def _loaded_after(imports: str) -> list[str]:
    code = (
        f"import sys, json, {imports}; "
        "print(json.dumps(sorted(m for m in ('scipy', 'rliable', 'arch', 'matplotlib') if m in sys.modules)))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_importing_the_statistics_stays_light():
    assert _loaded_after("planboot.experiments.stats") == []  # numpy only: scipy and rliable on first use
    # nor do the store, the runner and the reproduction pull in rliable or matplotlib
    loaded = _loaded_after("planboot.experiments.store, planboot.experiments.runner, planboot.experiments.reproduce")
    assert "rliable" not in loaded and "arch" not in loaded and "matplotlib" not in loaded


@pytest.mark.parametrize(
    ("vs", "words"),
    [
        # both tests under 0.05: the higher mean is better, whichever arm it is
        (
            {"welch_p": 0.01, "mannwhitney_p": 0.02, "p_improvement_ci": [0.3, 0.9], "mean_a": 0.9, "mean_b": 0.5},
            "planner better",
        ),
        (
            {"welch_p": 0.01, "mannwhitney_p": 0.02, "p_improvement_ci": [0.1, 0.6], "mean_a": 0.5, "mean_b": 0.9},
            "ppo better",
        ),
        # one test alone is not enough (docs/baselines.md's old "beats" on Mann-Whitney alone)
        (
            {
                "welch_p": 0.075,
                "mannwhitney_p": 0.019,
                "p_improvement_ci": [0.0, 0.51],
                "mean_a": 0.861,
                "mean_b": 0.884,
            },
            "ppo ahead, n.s.",
        ),
        # a P(improvement) interval that excludes 0.5 is, either way
        (
            {
                "welch_p": 0.28,
                "mannwhitney_p": 0.0031,
                "p_improvement_ci": [0.76, 1.0],
                "mean_a": 0.914,
                "mean_b": 0.804,
            },
            "planner better",
        ),
        (
            {
                "welch_p": 0.094,
                "mannwhitney_p": 0.00072,
                "p_improvement_ci": [0.0, 0.17],
                "mean_a": 0.926,
                "mean_b": 0.947,
            },
            "ppo better",
        ),
        # neither: ahead in the mean, or level where the printed means agree
        (
            {
                "welch_p": 0.33,
                "mannwhitney_p": 0.083,
                "p_improvement_ci": [0.38, 1.0],
                "mean_a": 0.914,
                "mean_b": 0.712,
            },
            "planner ahead, n.s.",
        ),
        (
            {"welch_p": None, "mannwhitney_p": None, "p_improvement_ci": [0.5, 0.5], "mean_a": -1e-9, "mean_b": 2e-9},
            "level",
        ),
        ({"mean_a": None, "mean_b": 0.5}, ""),
    ],
)
def test_verdict_is_the_docs_rule_for_beats(vs, words):
    assert stats.verdict({"a": "planner", "b": "ppo", **vs}) == words
