"""The traced decision loops kept on disk (evaluation.program_store): read back, they decide as a loop traced anew,
and their key changes with everything the loop depends on or refuses what it cannot name."""

import dataclasses
import functools
import os
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bandits.policies import make_policy
from evaluation import compiled_programs, program_store


def _experiment():
    from bandits import synthetic_instance
    from evaluation import ExperimentConfig, run_experiment
    from evaluation.scenarios import get_scenario

    instance = synthetic_instance(3, n_arms=3, n_features=2, n_pixels=40)
    prefs, targets = get_scenario("dynamic").schedule(instance, 12)
    policies = {"aif": make_policy("aif", gamma=8.0), "egreedy": make_policy("egreedy")}  # static fields, traced ones
    config = ExperimentConfig(n_runs=3, n_steps=12, seed=4)
    compiled_programs.clear()  # every loop is built here: traced, or read from the store
    return run_experiment(instance, policies, prefs, targets, config, progress=False)[1]


def _entries(folder):
    return sorted(p for p in folder.rglob("*.pkl"))


@pytest.fixture
def store(tmp_path, monkeypatch):
    """The store in a folder of this test's own (JAX's compilation cache stays where the session put it)."""
    monkeypatch.setenv("AIF_CMAB_JAX_CACHE", str(tmp_path / "jax"))
    exports = []
    export = program_store._export
    monkeypatch.setattr(program_store, "_export", lambda *a: exports.append(1) or export(*a))
    yield tmp_path / "jax" / "exported", exports
    compiled_programs.clear()


def test_a_loop_read_back_decides_exactly_as_a_loop_traced_anew(store, monkeypatch):
    folder, exports = store
    monkeypatch.setenv("AIF_CMAB_JAX_CACHE", "off")
    traced = _experiment()
    assert program_store.folder() is None and not exports  # off with the compilation cache: nothing exported

    monkeypatch.setenv("AIF_CMAB_JAX_CACHE", str(folder.parent))
    written = _experiment()
    assert len(exports) == 2 and len(_entries(folder)) == 2  # one loop per policy (the online back-end: one buffer)
    read = _experiment()
    assert len(exports) == 2, "a loop in the store was traced again"
    for results in (written, read):
        for name, result in traced.items():
            np.testing.assert_array_equal(result.choice, results[name].choice)
            np.testing.assert_array_equal(result.info.efe, results[name].info.efe)
            np.testing.assert_array_equal(result.info.action_probs, results[name].info.action_probs)


def test_an_unreadable_entry_is_traced_anew_and_written_again(store):
    folder, exports = store
    first = _experiment()
    for path in _entries(folder):
        path.write_bytes(path.read_bytes()[:100])  # truncated
    again = _experiment()
    assert len(exports) == 4
    for name in first:
        np.testing.assert_array_equal(first[name].choice, again[name].choice)
    _experiment()
    assert len(exports) == 4  # the entries written again are read


def test_a_folder_that_cannot_be_written_warns_once_and_the_run_goes_on(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("AIF_CMAB_JAX_CACHE", str(blocker))  # exported/ would have to be made inside a file
    with pytest.warns(UserWarning, match="cannot keep traced loops") as record:
        results = _experiment()
    assert sum("cannot keep traced loops" in str(w.message) for w in record) == 1
    assert {name: r.choice.shape for name, r in results.items()} == {name: (3, 12) for name in ("aif", "egreedy")}
    compiled_programs.clear()


@dataclasses.dataclass(frozen=True)
class _OutsidePolicy:
    gamma: float = 1.0


def test_the_key_text_follows_the_policy_s_structure_and_refuses_what_it_cannot_name():
    def text(policy):
        return program_store.stable_text(jax.tree.structure(policy))

    assert text(make_policy("aif")) == text(make_policy("aif", gamma=3.0))  # gamma is traced: an argument
    assert len({text(make_policy("aif", method=m)) for m in ("laplace", "mc", "unscented")}) == 3
    assert text(make_policy("aif", method="mc", n_samples=64)) != text(make_policy("aif", method="mc", n_samples=128))
    assert text(make_policy("bayes-ucb")) != text(make_policy("ts"))
    assert program_store.stable_text(_OutsidePolicy()) is None  # a type from outside the packages
    assert program_store.stable_text(lambda x: x) is None  # a function from outside the packages
    assert program_store.stable_text(object()) is None  # known only by its address
    assert program_store.stable_text({"b": (1, 2.5), "a": None}) == program_store.stable_text({"a": None, "b": (1, 2.5)})
    assert program_store.stable_text(1) != program_store.stable_text(1.0) != program_store.stable_text(True)


def test_a_package_function_is_named_by_its_code_and_what_it_closes_over():
    from inference.outcome_integrals import get_integrals

    unscented = [program_store.stable_text(get_integrals("unscented", kappa=k)) for k in (0.0, 1.0, 1.0)]
    assert unscented[0] is not None and unscented[0] != unscented[1] == unscented[2]
    assert program_store.stable_text(get_integrals("laplace")) != program_store.stable_text(get_integrals("probit"))


def test_arrays_are_named_by_their_bytes_and_large_ones_refused():
    a = np.arange(6.0).reshape(2, 3)
    b = a.copy()
    b[1, 2] += 1e-12
    assert program_store.stable_text(a) == program_store.stable_text(jnp.asarray(a)) != program_store.stable_text(b)
    assert program_store.stable_text(a.reshape(3, 2)) != program_store.stable_text(a)
    assert program_store.stable_text(np.zeros(program_store.MAX_CONSTANT_BYTES // 8 + 1)) is None


def test_arm_beliefs_of_a_model_from_outside_the_packages_are_not_stored():
    from helpers.outside_arm import STUDENT_T_ARM
    from inference.arms import arm_beliefs, construction_key

    inside = arm_beliefs("laplace-batch", n_arms=2, n_features=2, n_labels=3, capacity=4)
    assert program_store.stable_text(construction_key(inside)) is not None
    outside = arm_beliefs("laplace-batch", n_arms=2, n_features=2, n_labels=3, capacity=4, model=STUDENT_T_ARM)
    assert construction_key(outside) is None or program_store.stable_text(construction_key(outside)) is None


def test_the_code_digest_changes_with_any_package_file(tmp_path):
    for package in program_store.PACKAGES:
        (tmp_path / package / "sub").mkdir(parents=True)
        (tmp_path / package / "sub" / "a.py").write_text("x = 1\n")
    digest = program_store.code_digest.__wrapped__
    before = digest(tmp_path)
    (tmp_path / "models" / "sub" / "a.py").write_text("x = 2\n")
    assert digest(tmp_path) != before
    (tmp_path / "models" / "sub" / "a.py").write_text("x = 1\n")
    assert digest(tmp_path) == before
    (tmp_path / "evaluation" / "b.py").write_text("")
    assert digest(tmp_path) != before


def test_only_the_newest_code_digests_are_kept(tmp_path):
    for i in range(program_store.KEEP_DIGESTS + 2):
        (tmp_path / f"digest{i}").mkdir()
        os.utime(tmp_path / f"digest{i}", (1000 + i, 1000 + i))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        program_store._prune(tmp_path)
    kept = sorted(p.name for p in tmp_path.iterdir())
    assert kept == [f"digest{i}" for i in range(2, program_store.KEEP_DIGESTS + 2)]


@functools.cache
def _simulated_log():
    from bandits import synthetic_instance
    from bandits.policies import ActiveInference
    from bandits.preferences import ScheduledPreference
    from evaluation import ExperimentConfig, run_experiment
    from evaluation.logs import logs_from_experiment

    instance = synthetic_instance(2, n_arms=3, n_features=2, n_outcomes=4, n_pixels=40)
    preferences, targets = ScheduledPreference([1, 3], 4, period=4).table(8)
    config = ExperimentConfig(n_runs=2, n_steps=8)
    draws, results = run_experiment(instance, {"aif": ActiveInference(gamma=8.0)}, preferences, targets, config, progress=False)
    return logs_from_experiment(instance, draws, results, preferences, targets)["aif"]


def _replays(gammas):
    """The simulated log's replays (approximation "mc", two target policies) at each AIF gamma, none remembered before."""
    from bandits.policies import ActiveInference, EpsilonGreedy
    from evaluation.logs.replay import replay_log

    compiled_programs.clear()
    return [
        replay_log(_simulated_log(), method="mc", n_samples=64, policies={"aif": ActiveInference(gamma=g), "egreedy": EpsilonGreedy()})
        for g in gammas
    ]


def test_a_replay_read_back_equals_one_traced_anew_and_its_hyperparameters_stay_arguments(store, monkeypatch):
    folder, exports = store
    monkeypatch.setenv("AIF_CMAB_JAX_CACHE", "off")
    traced = _replays((8.0, 2.0))
    monkeypatch.setenv("AIF_CMAB_JAX_CACHE", str(folder.parent))
    _replays((8.0,))
    assert len(exports) == 1 and len(_entries(folder)) == 1  # the replay's program
    read = _replays((8.0, 2.0))  # gamma 2 was never stored: the same program, another argument
    assert len(exports) == 1, "a program in the store was traced again"
    for a, b in zip(traced, read):
        for field in ("q", "ambiguity", "predicted_reward"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        for name in a.policy_probs:
            np.testing.assert_array_equal(a.policy_probs[name], b.policy_probs[name])
    assert not np.array_equal(read[0].policy_probs["aif"], read[1].policy_probs["aif"])  # gamma reached the program
