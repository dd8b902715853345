"""``aif-cmab bench``: what a decision, an experiment and a larger study cost on this machine.

(a) one decision of a single agent (K = 10, C = 8, F = 14): the EFE of every
    arm plus the Laplace update of the chosen one, compiled, median of many;
(b) one full experiment: the paper's 6 policies x 100 runs x 150 steps (dynamic scenario),
    compilation and run time per policy, then the same in a new process that
    reads its compilations from the persistent cache (the warm time, the
    target's);
(c) the per-step cost of the AIF loop (most of (b)) as K, F, C and the number of runs grow;
(d) float32 against float64 for (a) (in the same process: :func:`models.computing_in`);
(e) the naive reference (:mod:`evaluation.reference`: the paper's
    D-dimensional Newton per arm and outcome in NumPy/SciPy) on the same
    decision, and the speed-up over it;
(f) one 100-run x 150-step AIF experiment (dynamic scenario, default sizes)
    per back-end, wall time with compilation (``--backends``);
(g) the cost of one update of a batch back-end (100 runs at once) as the
    arm's history buffer grows: what the history buckets buy;
(h) the belief-based policies' compile seconds and run seconds per step (100 runs x 50 steps,
    dynamic scenario): IDS and Bayes-UCB against Thompson sampling; their posterior draws (and
    Bayes-UCB's quantile root, :mod:`inference.conditional_quantile`) are their whole difference.

``aif-cmab bench --accuracy`` is the accuracy benchmark instead
(:mod:`evaluation.accuracy`): every back-end's posterior against long NUTS.

Every number is wall time on this machine, after compilation unless named
compile. Results print as a table and go to JSON.
"""

import json
import os
import platform
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from bandits.efe import expected_free_energy
from bandits.instance import synthetic_instance
from inference.backends.online_laplace import laplace_update
from inference.belief import GaussianBelief, prior_belief
from models import computing_in, with_precision

TARGETS = {
    "decision_ms": 1.0,
    "experiment_s": 20.0,
    "naive_speedup": 1000.0,
}

#: The six policies of the paper's experiment that the 20 s target of (b) was set for; the
#: dynamic scenario's later additions (ids, bayes-ucb, the running variants) are not in it.
PAPER_POLICIES = "aif,ts,ucb,egreedy,softmax,oracle"

#: Wall-time targets (seconds, compilation included) of (f): one 100 x 150 AIF experiment per back-end.
BACKEND_TARGETS = {"laplace": None, "laplace-batch": 60.0, "vi": 120.0, "nuts": 300.0, "smc": 90.0}


def verdict(measured: float, target: float, *, larger_is_better: bool = False) -> str:
    """``"met"`` or ``"missed"`` for a measured number against its target."""
    ok = measured >= target if larger_is_better else measured <= target
    return "met" if ok else "missed"


def _agent_state(instance, n_updates: int = 5):
    """Beliefs of all arms after ``n_updates`` observations each (not the prior: Newton then does real work)."""
    base = prior_belief(instance.n_features, instance.n_outcomes)
    update = jax.jit(lambda b, x, o: laplace_update(b, x, o, n_outcomes=instance.n_outcomes))
    means, covs = [], []
    for k in range(instance.n_arms):
        b = base
        for t in range(n_updates):
            b = update(b, jnp.asarray(instance.contexts[k, t]), jnp.asarray(instance.labels[k, t]))
        means.append(b.mean)
        covs.append(b.cov)
    return GaussianBelief(jnp.stack(means), jnp.stack(covs))


def _preference(n_outcomes, target=4):
    pref = np.full(n_outcomes, 0.2 / (n_outcomes - 1))
    pref[target] = 0.8
    return jnp.asarray(pref)


def _median_seconds(fn, *args, repeats: int = 50):
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def bench_decision(repeats: int = 100) -> dict:
    """(a) EFE of all 10 arms + the update of the argmin arm, one compiled function."""
    instance = synthetic_instance(0)
    beliefs = _agent_state(instance)
    contexts = jnp.asarray(instance.contexts[:, 20])
    pref = _preference(instance.n_outcomes)

    @jax.jit
    def decide(beliefs, contexts, pref, outcome):
        efe = expected_free_energy(beliefs, contexts, pref)
        arm = jnp.argmin(efe.G)
        chosen = jax.tree.map(lambda a: a[arm], beliefs)
        return arm, efe.G, laplace_update(chosen, contexts[arm], outcome, n_outcomes=pref.shape[0])

    seconds = _median_seconds(decide, beliefs, contexts, pref, jnp.asarray(3), repeats=repeats)
    efe_only = jax.jit(lambda b, x, p: expected_free_energy(b, x, p).G)
    return {
        "decision_ms": 1e3 * seconds,
        "efe_all_arms_ms": 1e3 * _median_seconds(efe_only, beliefs, contexts, pref, repeats=repeats),
        "dtype": str(beliefs.mean.dtype),
    }


def bench_experiment(n_runs: int = 100, n_steps: int = 150, progress: bool = False, policies: str = PAPER_POLICIES) -> dict:
    """(b) the paper's six policies (:data:`PAPER_POLICIES`) on the dynamic scenario, on the paper-size synthetic instance."""
    from evaluation import compiled_programs
    from evaluation.experiment import run_scenario

    compiled_programs.clear()  # the compile seconds are this process's first (the persistent cache may still serve)
    t0 = time.perf_counter()
    ds = run_scenario("dynamic", policies=policies, n_runs=n_runs, n_steps=n_steps, instance=synthetic_instance(0), progress=progress)
    wall = time.perf_counter() - t0
    compile_s = {str(p): float(ds["compile_seconds"].sel(policy=p)) for p in ds["policy"].values}
    run_s = {str(p): float(ds["run_seconds"].sel(policy=p)) for p in ds["policy"].values}
    return {"experiment_s": wall, "runs": n_runs, "steps": n_steps, "compile_s": compile_s, "run_s": run_s, "policies": list(compile_s)}


def _loop_step_seconds(policy_name: str, n_arms: int, n_features: int, n_outcomes: int, n_runs: int, n_steps: int) -> float:
    from bandits.policies import make_policy
    from evaluation.runner import ExperimentConfig, run_experiment

    instance = synthetic_instance(
        0, n_arms=n_arms, n_features=n_features, n_outcomes=n_outcomes, n_pixels=200, present=(min(3, n_outcomes - 1), min(7, n_outcomes))
    )
    pref = np.tile(np.asarray(_preference(n_outcomes, 0)), (n_steps, 1))
    targets = np.zeros(n_steps, np.int32)
    config = ExperimentConfig(n_runs=n_runs, n_steps=n_steps)
    _, res = run_experiment(instance, {policy_name: make_policy(policy_name)}, pref, targets, config, progress=False)
    return res[policy_name].run_seconds / n_steps


SCALING = {
    "K": [5, 10, 20, 40, 80],
    "F": [4, 8, 14, 28],
    "C": [3, 8, 16, 32],
    "runs": [1, 10, 100, 1000],
}


def bench_scaling(n_steps: int = 3, base_runs: int = 10, axes=SCALING, policies=("aif",)) -> dict:
    """(c) per-step seconds of the compiled loop, one axis varied at a time from K=10, F=14, C=8, runs=base_runs."""
    out, seen = {}, {}
    for policy in policies:
        for axis, values in axes.items():
            for v in values:
                k, f, c, r = 10, 14, 8, base_runs
                k, f, c, r = {"K": (v, f, c, r), "F": (k, v, c, r), "C": (k, f, v, r), "runs": (k, f, c, v)}[axis]
                if (policy, k, f, c, r) not in seen:  # the base point sits on every axis: time it once
                    seen[policy, k, f, c, r] = _loop_step_seconds(policy, k, c, f, r, n_steps)
                out[f"{policy} {axis}={v}"] = seen[policy, k, f, c, r]
    return out


#: The belief-based policies whose cost per step (h) compares with Thompson sampling's; the target is a ratio.
POLICY_COSTS = "ts,aif,ids,bayes-ucb"
#: (h): IDS and Bayes-UCB at most this many times Thompson sampling's run time per step.
POLICY_COST_RATIO = 2.0


def bench_policy_costs(n_runs: int = 100, n_steps: int = 50, policies: str = POLICY_COSTS) -> dict:
    """(h) compile seconds and run seconds per step of each belief-based policy, dynamic scenario, paper-size instance."""
    from evaluation import compiled_programs
    from evaluation.experiment import run_scenario

    compiled_programs.clear()  # (b) compiled the same loops in this process
    ds = run_scenario("dynamic", policies=policies, n_runs=n_runs, n_steps=n_steps, instance=synthetic_instance(0), progress=False)
    names = [str(p) for p in ds["policy"].values]
    return {
        "runs": n_runs,
        "steps": n_steps,
        "compile_s": {p: float(ds["compile_seconds"].sel(policy=p)) for p in names},
        "step_s": {p: float(ds["run_seconds"].sel(policy=p)) / n_steps for p in names},
    }


def bench_experiment_warm(n_runs: int = 100, n_steps: int = 150) -> dict:
    """(b) again in a fresh process: with the persistent compilation cache it compiles nothing new (the warm time)."""
    code = (
        "import json; from inference.compilation_cache import enable_compilation_cache; enable_compilation_cache(); "
        f"from evaluation.bench import bench_experiment; print(json.dumps(bench_experiment({n_runs}, {n_steps})))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=1800, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def bench_float32(repeats: int = 100) -> dict:
    """(d) (a) again with float32 (JAX's 64-bit mode off inside :func:`models.computing_in`)."""
    with computing_in("float32"):
        return bench_decision(repeats)


def _load_naive(path=None):
    """The naive reference: :mod:`evaluation.reference`, or the module at ``path`` (same functions)."""
    import importlib.util

    if path is None:
        from evaluation import reference

        return reference
    spec = importlib.util.spec_from_file_location("naive_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def bench_naive(path=None, n_decisions: int = 2) -> dict:
    """(e) the paper's way, on the same state as (a); seconds per decision (median over ``n_decisions``)."""
    naive = _load_naive(path)
    instance = synthetic_instance(0)
    beliefs = _agent_state(instance)
    means, covs = np.asarray(beliefs.mean), np.asarray(beliefs.cov)
    pref = np.asarray(_preference(instance.n_outcomes))
    times = []
    for t in range(n_decisions):
        contexts = instance.contexts[:, 20 + t]
        t0 = time.perf_counter()
        naive.naive_decision(means, covs, contexts, pref, lambda arm: 3)
        times.append(time.perf_counter() - t0)
    return {"naive_decision_s": float(np.median(times)), "n_decisions": n_decisions}


def bench_backends(backends, *, n_runs: int = 100, n_steps: int = 150, progress: bool = False, instance=None) -> dict:
    """(f) wall seconds (compilation included) of one AIF experiment per back-end, dynamic scenario (default instance)."""
    from evaluation.experiment import run_scenario

    if instance is None:
        from bandits.scene import default_instance

        instance = default_instance(progress=progress)
    from evaluation import compiled_programs

    out = {}
    for name in backends:
        compiled_programs.clear()  # each back-end's wall time includes its own compilation
        t0 = time.perf_counter()
        ds = run_scenario("dynamic", policies="aif", n_runs=n_runs, n_steps=n_steps, backend=name, instance=instance, progress=progress)
        out[name] = {"wall_s": time.perf_counter() - t0, "compile_s": float(ds["compile_seconds"].sum()), "runs": n_runs, "steps": n_steps}
    return out


def bench_update_growth(backend: str = "laplace-batch", lengths=(16, 32, 64, 128), n_runs: int = 100, repeats: int = 3) -> dict:
    """(g) seconds of one update of ``backend`` for ``n_runs`` runs at once, per history length (half full)."""
    from inference.arms import arm_beliefs

    instance = synthetic_instance(0)
    k, c, f = instance.n_arms, instance.n_features, instance.n_outcomes
    out = {}
    for length in lengths:
        arms = arm_beliefs(backend, n_arms=k, n_features=c, n_labels=f, capacity=length)
        state = jax.vmap(arms.init)(jax.random.split(jax.random.PRNGKey(length), n_runs))
        update = jax.jit(jax.vmap(lambda s, key, x, o: arms.update(key, s, 0, x, o)[0], in_axes=(0, 0, None, None)))

        def observe(state, i):
            keys = jax.random.split(jax.random.PRNGKey(i), n_runs)
            return update(state, keys, jnp.asarray(instance.contexts[0, i]), jnp.asarray(instance.labels[0, i]))

        for i in range(length // 2):  # half full: the rows an update then conditions on
            state = observe(state, i)
        times = []
        for i in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(observe(state, length // 2 + i))
            times.append(time.perf_counter() - t0)
        out[str(length)] = float(np.min(times))
    return {"backend": backend, "runs": n_runs, "update_s": out}


def machine_info() -> dict:
    """The device (and its kind), the CPU cores and the versions: the first line of every bench table."""
    devices = jax.devices()
    return {
        "python": platform.python_version(),
        "jax": jax.__version__,
        "devices": [str(d) for d in devices],
        "device_kind": devices[0].device_kind,
        "cpus": os.cpu_count(),
    }


def machine_line(machine: dict) -> str:
    """``machine_info()`` as the table's first line."""
    kind = f" ({machine['device_kind']})" if machine.get("device_kind") else ""
    return f"device: {', '.join(machine['devices'])}{kind}; {machine['cpus']} CPU cores; JAX {machine['jax']}, Python {machine['python']}"


@with_precision
def run_bench(
    *, quick: bool = False, naive: bool = True, naive_path=None, progress: bool = False, backends=(), precision: str = "float64"
) -> dict:
    """All of (a)-(h) ((f) for the ``backends`` named); ``quick`` shrinks (b), (c), (f), (g) and (h) for a smoke test.

    Everything but (d) runs at ``precision`` (float64 by default).

    (e) times :mod:`evaluation.reference` (or the module at ``naive_path``) unless ``naive`` is false.
    """
    result = {"machine": machine_info()}
    result["decision"] = bench_decision(20 if quick else 100)
    result["float32"] = bench_float32(20 if quick else 100)
    sizes = (4, 10) if quick else (100, 150)
    result["experiment"] = bench_experiment(*sizes, progress=progress)
    from inference.compilation_cache import cache_folder

    if cache_folder() is not None:  # the same experiment in a new process reads its compilations from the cache
        result["experiment_warm"] = bench_experiment_warm(*sizes)
    axes = {"K": [5, 10], "runs": [1, 10]} if quick else SCALING
    result["scaling_step_s"] = bench_scaling(n_steps=2 if quick else 3, base_runs=2 if quick else 10, axes=axes)
    if naive:
        result["naive"] = bench_naive(naive_path, 1)
        result["naive"]["speedup"] = result["naive"]["naive_decision_s"] / (result["decision"]["decision_ms"] / 1e3)
    result["update_growth"] = bench_update_growth(
        lengths=(8, 16) if quick else (16, 32, 64, 128), n_runs=4 if quick else 100, repeats=1 if quick else 3
    )
    result["policy_costs"] = bench_policy_costs(*((4, 4) if quick else (100, 50)))
    if backends:
        runs, steps = (3, 8) if quick else (100, 150)
        result["backends"] = bench_backends(backends, n_runs=runs, n_steps=steps, progress=progress)
    return result


def format_table(result: dict) -> str:
    """The bench result as a plain-text table with the targets beside."""
    d, e = result["decision"], result["experiment"]
    rows = [
        (
            "(a) one decision, K=10 C=8 F=14 (EFE all arms + update)",
            f"{d['decision_ms']:.2f} ms",
            f"<= {TARGETS['decision_ms']:g} ms: {verdict(d['decision_ms'], TARGETS['decision_ms'])}",
        ),
        ("    EFE of all 10 arms alone", f"{d['efe_all_arms_ms']:.2f} ms", ""),
        (
            f"(b) {len(e.get('policies', e['compile_s']))} policies x {e['runs']} runs x {e['steps']} steps, wall",
            f"{e['experiment_s']:.1f} s",
            "the cache as it was (cold on a first run); the target is for the warm row below"
            if "experiment_warm" in result
            else f"<= {TARGETS['experiment_s']:g} s: {verdict(e['experiment_s'], TARGETS['experiment_s'])}"
            if (e["runs"], e["steps"]) == (100, 150)
            else f"<= {TARGETS['experiment_s']:g} s at 100 x 150 only",
        ),
    ]
    for p in e["compile_s"]:
        rows.append((f"    {p}: compile / run", f"{e['compile_s'][p]:.1f} / {e['run_s'][p]:.1f} s", ""))
    warm = result.get("experiment_warm")
    if warm:
        compile_s = sum(warm["compile_s"].values())
        rows.append(
            (
                f"    the same in a new process, warm cache (compile {compile_s:.1f} s)",
                f"{warm['experiment_s']:.1f} s",
                f"<= {TARGETS['experiment_s']:g} s: {verdict(warm['experiment_s'], TARGETS['experiment_s'])}"
                if (e["runs"], e["steps"]) == (100, 150)
                else f"<= {TARGETS['experiment_s']:g} s at 100 x 150 only",
            )
        )
    for name, sec in result["scaling_step_s"].items():
        rows.append((f"(c) per step, {name}", f"{1e3 * sec:.2f} ms", "linear in K and runs"))
    f32 = result["float32"]
    rows.append(("(d) one decision, float32", f"{f32['decision_ms']:.2f} ms", f"float64 {d['decision_ms']:.2f} ms"))
    if "naive" in result:
        n = result["naive"]
        rows.append(("(e) naive D-dim Newton (NumPy/SciPy), one decision", f"{n['naive_decision_s']:.2f} s", ""))
        rows.append(
            (
                "    speed-up of (a) over it",
                f"{n['speedup']:.0f}x",
                f">= {TARGETS['naive_speedup']:g}x: {verdict(n['speedup'], TARGETS['naive_speedup'], larger_is_better=True)}",
            )
        )
    for name, b in result.get("backends", {}).items():
        target = BACKEND_TARGETS.get(name)
        note = "" if target is None else f"<= {target:g} s: {verdict(b['wall_s'], target)}"
        if target is not None and (b["runs"], b["steps"]) != (100, 150):
            note = f"<= {target:g} s at 100 x 150 only"
        rows.append((f"(f) AIF, {name}, {b['runs']} x {b['steps']} (compile {b['compile_s']:.0f} s)", f"{b['wall_s']:.1f} s", note))
    costs = result.get("policy_costs")
    if costs:
        ts = costs["step_s"].get("ts")
        for name, sec in costs["step_s"].items():
            note = ""
            if ts and name in ("ids", "bayes-ucb"):
                ratio = sec / ts
                note = f"{ratio:.1f}x ts; <= {POLICY_COST_RATIO:g}x: {verdict(ratio, POLICY_COST_RATIO)}"
            rows.append(
                (
                    f"(h) {name} per step, {costs['runs']} runs (compile {costs['compile_s'][name]:.1f} s)",
                    f"{1e3 * sec:.1f} ms",
                    note,
                )
            )
    growth = result.get("update_growth")
    if growth:
        for length, sec in growth["update_s"].items():
            rows.append(
                (
                    f"(g) one {growth['backend']} update, {growth['runs']} runs, buffer {length}",
                    f"{1e3 * sec:.1f} ms",
                    "grows with the buffer",
                )
            )
    return rows_table(rows, result.get("machine"))


def rows_table(rows, machine: dict | None = None) -> str:
    """Rows of (benchmark, measured, target) as a plain-text table, the machine's line first."""
    width = max(len(r[0]) for r in rows)
    lines = [f"{'benchmark':<{width}}  {'measured':>16}  target", "-" * (width + 34)]
    if machine:  # the device first: a number means little without it
        lines.insert(0, machine_line(machine))
    lines += [f"{a:<{width}}  {b:>16}  {c}" for a, b, c in rows]
    return "\n".join(lines)
