"""The report: verdict rules on hand-made results, and the whole report on a small real experiment."""

import numpy as np
import pytest
import xarray as xr

from bandits import synthetic_instance
from evaluation import run_scenario, write_netcdf
from evaluation.report import claims, random_choice_regret, write_report

POLICIES = ["aif", "ts", "ucb", "egreedy", "softmax", "oracle"]


def _fake(final_means, n_runs=40, n_steps=10, seed=0, noise=0.5, targets=("pyrophyllite",), finals=None, policies=POLICIES):
    """Results whose final regrets per policy have the given means (regret spread evenly over steps).

    Three sites with psi (0.1, 0.2, 0.3) for every target; every policy chooses site 0, the worst.
    """
    rng = np.random.default_rng(seed)
    if finals is None:
        finals = np.array([m + noise * rng.standard_normal(n_runs) if m else np.zeros(n_runs) for m in final_means])
    regret = np.repeat(finals[:, :, None] / n_steps, n_steps, axis=2)
    psi = np.tile(np.linspace(0.1, 0.3, 3), (n_runs, n_steps, 1))
    labels = ["pyrophyllite", "kaolinite", "mica"]
    names = [targets[(t // 5) % len(targets)] for t in range(n_steps)]
    hit = np.zeros((n_runs, n_steps, 3), np.int8)
    hit[:, ::2, 2] = 1  # site 2 hits at every other step, site 1 at every fourth, site 0 never
    hit[:, ::4, 1] = 1
    return xr.Dataset(
        {
            "regret": (("policy", "run", "step"), regret),
            "cumulative_regret": (("policy", "run", "step"), regret.cumsum(-1)),
            "realized_regret": (("policy", "run", "step"), regret.cumsum(-1)),
            "site_regret": (("policy", "run", "step"), regret.cumsum(-1)),
            "choice": (("policy", "run", "step"), np.zeros(regret.shape, np.int32)),
            "psi": (("run", "step", "arm"), psi),
            "site_psi": (("arm", "outcome"), np.tile(np.linspace(0.1, 0.3, 3)[:, None], (1, 3))),
            "hit": (("run", "step", "arm"), hit),
            "oracle_reward": (("run", "step"), hit[:, :, 2]),
            "target": ("step", [labels.index(n) for n in names]),
            "best_site": ("step", np.full(n_steps, 2)),
            "target_name": ("step", names),
        },
        coords={"policy": list(policies), "step": np.arange(n_steps), "arm": ["s0", "s1", "s2"], "outcome": labels},
    )


def test_random_choice_regret_by_hand():
    ds = _fake([1, 1, 1, 1, 1, 0], n_steps=10)
    # psi (0.1, 0.2, 0.3): max - mean = 0.1 per step, 10 steps
    assert random_choice_regret(ds)[0] == pytest.approx(1.0)
    assert random_choice_regret(ds, "site_regret")[0] == pytest.approx(1.0)
    # oracle hits at steps 0, 2, 4, 6, 8 (5); random expects (0 + 1 + 1) / 3 at steps 0, 4, 8 and 1 / 3 at 2, 6
    assert random_choice_regret(ds, "realized_regret")[0] == pytest.approx(5 - (3 * 2 / 3 + 2 / 3))


def test_verdicts_follow_the_stated_rules():
    stationary_yes = _fake([5.0, 9.0, 9.5, 8.0, 6.0, 0])
    stationary_no = _fake([9.0, 5.0, 9.5, 8.0, 6.0, 0])
    dynamic_yes = _fake([5.0, 9.0, 9.5, 8.0, 6.0, 0], targets=("kaolinite", "mica"))
    # AIF ahead of softmax by 0.1 on average, paired differences alternating +2.0 / -1.8: se 0.3.
    close = np.stack([np.tile([5.0, 7.0], 20), np.full(40, 9.0), np.full(40, 9.5), np.full(40, 8.0), np.tile([7.0, 5.2], 20), np.zeros(40)])
    dynamic_close = _fake(None, finals=close, targets=("kaolinite", "mica"))
    dynamic_no = _fake([7.0, 9.0, 9.5, 8.0, 6.0, 0], targets=("kaolinite", "mica"))
    assert claims(stationary_yes, dynamic_yes)[0]["verdict"] == "holds"
    assert claims(stationary_yes, dynamic_yes)[1]["verdict"] == "holds"
    first = claims(stationary_no, dynamic_close)
    assert first[0]["verdict"] == "does not hold" and "ts and softmax" in first[0]["why"]
    assert first[1]["verdict"] == "holds, but within two standard errors"
    assert "softmax - AIF = +0.10" in first[1]["measured"]
    assert claims(stationary_no, dynamic_no)[1]["verdict"] == "does not hold"
    # Every policy sits at site 0 while site 2 is best: every learning run is stuck by the best-site rule,
    # and by the regret-rate rule too (the late rate equals the early one).
    stuck = claims(stationary_yes, dynamic_yes)[-1]
    assert stuck["verdict"] == "does not hold"
    assert "aif 100%" in stuck["measured"].split(";")[0] and "aif 100%" in stuck["measured"].split(";")[1]


def test_dynamic_claim_is_judged_against_both_baseline_variants():
    """AIF beats the classic baselines on running statistics but not softmax on the current target's."""
    policies = [*POLICIES[:5], "ucb (running)", "egreedy (running)", "softmax (running)", "ids", "oracle"]
    dynamic = _fake([6.0, 9.0, 9.5, 8.0, 5.0, 9.0, 9.0, 9.0, 7.0, 0], targets=("kaolinite", "mica"), policies=policies, noise=0.1)
    stationary = _fake([5.0, 9.0, 9.5, 8.0, 6.0, 9.0, 9.0, 9.0, 7.0, 0], policies=policies, noise=0.1)
    found = claims(stationary, dynamic)
    assert [c["verdict"] for c in found[1:3]] == ["does not hold", "holds"]
    assert "current target's statistics" in found[1]["claim"] and "running mean" in found[2]["claim"]
    assert "softmax (running)" in found[2]["measured"] and "softmax (running)" not in found[1]["measured"]
    assert "With ids and bayes-ucb beside them" in found[1]["measured"] and "ids 7.0" in found[1]["measured"]


@pytest.mark.slow
def test_report_on_a_small_experiment(tmp_path):
    instance = synthetic_instance(0, n_arms=4, n_features=3, n_pixels=50)
    for name, steps in (("stationary", 10), ("dynamic", 25)):
        ds = run_scenario(name, n_runs=3, n_steps=steps, instance=instance, progress=False)
        write_netcdf(ds, tmp_path / f"{name}.nc")
    path = write_report(tmp_path)
    text = path.read_text()
    assert "| stationary | aif |" in text and "| dynamic | oracle | 0.00 ± 0.00 | 0.00 |" in text
    for claim in ("stationary preference", "dynamic preference", "running mean of rewards", "35 %", "What each policy knows"):
        assert claim in text
    for name in ("ids", "bayes-ucb", "egreedy (running)"):
        assert f"| dynamic | {name} |" in text
    assert "| best / runner-up |" in text  # the psi table
    for png in (
        "stationary_regret",
        "stationary_site_regret",
        "stationary_split",
        "stationary_choices",
        "dynamic_choices",
        "preference_schedules",
        "stuck_share",
    ):
        assert (tmp_path / "figures" / f"{png}.png").read_bytes()[:4] == b"\x89PNG"
        assert f"(figures/{png}.png)" in text


@pytest.mark.parametrize(
    "make, which, reason",
    [
        (
            lambda: (_fake([5.0, 9.0, 9.5, 8.0, 6.0, 0], n_runs=3), _fake([5.0, 9.0, 9.5, 8.0, 6.0, 0], targets=("kaolinite", "mica"))),
            0,
            "3 runs",
        ),
        (
            lambda: (_fake([5.0, 9.0, 9.5, 8.0, 6.0, 0], n_steps=5), _fake([5.0, 9.0, 9.5, 8.0, 6.0, 0], targets=("kaolinite", "mica"))),
            0,
            "5 steps",
        ),
        (lambda: (_fake([5.0, 9.0, 9.5, 8.0, 6.0, 0]), _fake([5.0, 9.0, 9.5, 8.0, 6.0, 0])), 1, "the target never changes"),
        (lambda: (_fake([5.0, 9.0, 9.5, 8.0, 6.0, 0], targets=("kaolinite", "mica")),) * 2, 0, "not a stationary experiment"),
    ],
)
def test_a_claim_without_the_evidence_for_a_verdict_is_not_judged(make, which, reason):
    """3 runs, 5 steps, a 'dynamic' file whose target never changes (a copy of stationary results), a switching 'stationary' one."""
    stationary, dynamic = make()
    found = claims(stationary, dynamic)
    assert found[which]["verdict"] == "not judged" and reason in found[which]["why"]
    if which == 0:
        assert found[-1]["verdict"] == "not judged"  # the stuck claim is about the stationary runs too


def test_a_foreign_trials_file_is_refused_before_any_figure(tmp_path):
    from evaluation.report import read_trials

    path = tmp_path / "trials.nc"
    xr.Dataset({"x": ("a", [1.0])}).to_netcdf(path)
    with pytest.raises(ValueError, match="is not an initial-trials file"):
        read_trials(path)
