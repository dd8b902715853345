r"""``aif-cmab bench --accuracy``: every back-end's posterior against a long NUTS reference, at the paper's sizes.

For arms of the default instance (C = 8, F = 14, D = 126) the history of an
arm is what the runner draws there (:func:`bandits.environment.draw_experiment`,
run 0: the pixels the site shows at steps 0, 1, ...). Each back-end updates
on it observation by observation, in ``lanes`` vmapped copies with their own
keys (as the runner's runs), the history buffer grown in the runner's buckets
(:mod:`inference.history`); after ``n`` = 5, 20, 50 and 150 observations its
belief is compared with the reference posterior of the same history:

- a long NUTS run of the NumPyro program on the raw parameterisation
  (NumPyro ``MCMC(NUTS)``, ``chains x draws``; independent of the
  contrast parameterisation the back-ends may use), its convergence checked
  by ArviZ (largest r-hat, least bulk ESS);
- **mean error**: :math:`|\hat\mu_d - \mu^{ref}_d| / \sigma^{ref}_d`, averaged
  over the D coordinates and at the worst one (a belief of S independent draws
  has a floor of about :math:`0.8/\sqrt S` averaged and :math:`2.7/\sqrt S` at the worst of 126);
- **sd ratio**: :math:`\hat\sigma_d / \sigma^{ref}_d`, its median over coordinates;
- **predictive error**: the total variation
  :math:`\tfrac12 \sum_o |q(o \mid x) - q^{ref}(o \mid x)|` of the predictive
  :math:`q(o \mid x) = \mathbb{E}[\mathrm{softmax}(\tilde x^T \Theta)]` at
  ``n_heldout`` held-out contexts of the arm (pixels of its pool), averaged over
  them; a Gaussian belief's predictive from 4000 of its draws (what the EFE
  integrates; about 0.03 at 100 draws over 14 labels is the floor of a sample belief);
- **covariance error** (relative Frobenius) only where both sides have at
  least 256 draws (fewer are noise in 126 dimensions) or the belief is Gaussian;
- **seconds per update** at ``lanes`` runs at once, compiled, per segment of
  the history (its buffer length), and the compilation;
- the **floor** of a sample belief: the same measures for as many independent
  draws of the reference itself (:func:`sampling_floor`), what an exact sampler
  of that size would score.

Every number is the mean over the lanes and the arms (the worst coordinate
is the worst over arms of the lane-averaged error).
"""

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from models import with_precision

#: Observations after which the beliefs are compared (the issue's n = 5, 20, 50, 150).
ACCURACY_COUNTS = (5, 20, 50, 150)
#: Arms of the default instance compared (sites with different label mixes).
ACCURACY_ARMS = (0, 3, 6, 9)
#: Targets of the accurate back-end at every n: worst-coordinate mean error (reference sd) and predictive TV.
ACCURATE_TARGETS = {"mean_error_max": 0.25, "predictive_tv": 0.02}
#: The back-end those targets are for.
ACCURATE_BACKEND = "smc"


class ArmHistory(NamedTuple):
    """One arm's drawn history and held-out contexts."""

    arm: int
    contexts: np.ndarray  # (N, C)
    outcomes: np.ndarray  # (N,)
    heldout: np.ndarray  # (H, C)


def arm_histories(instance, arms=ACCURACY_ARMS, n_max: int = max(ACCURACY_COUNTS), n_heldout: int = 50, seed: int = 0) -> list:
    """The histories the runner draws at ``arms`` (run 0, steps 0..n_max-1; label mode) and held-out pixels of each arm."""
    from bandits.environment import EnvironmentArrays, draw_experiment

    env = EnvironmentArrays.from_instance(instance)
    draws = draw_experiment(jax.random.PRNGKey(seed), env, jnp.zeros(n_max, jnp.int32), 1, "label")
    rng = np.random.default_rng(seed)
    out = []
    for arm in arms:
        pool = int(instance.n_pixels[arm])
        heldout = instance.contexts[arm, rng.choice(pool, size=min(n_heldout, pool), replace=False)]
        out.append(ArmHistory(int(arm), np.asarray(draws.contexts[0, :, arm]), np.asarray(draws.outcomes[0, :, arm]), np.asarray(heldout)))
    return out


class ReferencePosterior(NamedTuple):
    """Draws of a long NUTS run and its convergence."""

    draws: np.ndarray  # (chains * draws, D)
    rhat: float  # largest over coordinates
    ess_bulk: float  # least over coordinates
    divergences: int
    seconds: float


def reference_posterior(
    contexts,
    outcomes,
    n_outcomes: int,
    *,
    chains: int = 4,
    draws: int = 2000,
    warmup: int = 1000,
    seed: int = 0,
    prior_mean=0.5,
    prior_var=5.0,
) -> ReferencePosterior:
    """NumPyro NUTS on the softmax arm program (raw parameterisation), ``chains`` vectorised chains, checked by ArviZ."""
    # NumPyro before ArviZ, or from_numpyro finds no numpyro.infer.initialization (tests/inference/test_backends.py says why)
    from numpyro.infer import MCMC, NUTS  # isort: skip
    import arviz as az

    from models.softmax_arm import softmax_arm

    t0 = time.perf_counter()
    mcmc = MCMC(
        NUTS(softmax_arm, max_tree_depth=8),
        num_warmup=warmup,
        num_samples=draws,
        num_chains=chains,
        chain_method="vectorized",
        progress_bar=False,
    )
    mcmc.run(
        jax.random.PRNGKey(seed),
        jnp.asarray(contexts),
        jnp.asarray(outcomes, jnp.int32),
        n_outcomes=n_outcomes,
        prior_mean=prior_mean,
        prior_var=prior_var,
        extra_fields=("diverging",),
    )
    tree = az.from_numpyro(mcmc)
    theta = np.asarray(mcmc.get_samples()["theta"])
    rhat = float(np.max(az.rhat(tree)["theta"].values))
    ess = float(np.min(az.ess(tree, method="bulk")["theta"].values))
    divergences = int(np.sum(np.asarray(mcmc.get_extra_fields()["diverging"])))
    return ReferencePosterior(theta.reshape(theta.shape[0], -1), rhat, ess, divergences, time.perf_counter() - t0)


def predictive(draws: np.ndarray, contexts: np.ndarray, n_outcomes: int) -> np.ndarray:
    """``q(o | x) = mean over draws of softmax(x~^T Theta)``: ``(S, D), (H, C) -> (H, F)``."""
    theta = jnp.reshape(jnp.asarray(draws), (draws.shape[0], -1, n_outcomes))
    x_aug = jnp.concatenate([jnp.asarray(contexts), jnp.ones((contexts.shape[0], 1), theta.dtype)], axis=-1)
    return np.asarray(jnp.mean(jax.nn.softmax(jnp.einsum("hc,scf->shf", x_aug, theta), axis=-1), axis=0))


def belief_draws(belief, key, n_gaussian: int = 4000):
    """Draws of a belief ``(lanes, S, D)`` and whether it is Gaussian: a sample belief's own, a Gaussian's ``n_gaussian``."""
    if hasattr(belief, "draws"):
        return np.asarray(belief.draws), False
    normal = jax.random.normal(key, belief.mean.shape[:-1] + (n_gaussian, belief.mean.shape[-1]), belief.mean.dtype)
    chol = jnp.linalg.cholesky(belief.cov)
    return np.asarray(belief.mean[..., None, :] + jnp.einsum("...sd,...ed->...se", normal, chol)), True


def compare(draws: np.ndarray, gaussian: bool, reference: ReferencePosterior, heldout: np.ndarray, n_outcomes: int, exact=None) -> dict:
    """The measures of one lane's belief against the reference (the module docstring); ``exact`` = (mean, cov) of a Gaussian."""
    ref = reference.draws
    ref_mean, ref_sd = ref.mean(0), ref.std(0)
    mean, sd = (exact[0], np.sqrt(np.diag(exact[1]))) if exact is not None else (draws.mean(0), draws.std(0))
    err = np.abs(mean - ref_mean) / ref_sd
    tv = 0.5 * np.abs(predictive(draws, heldout, n_outcomes) - predictive(ref, heldout, n_outcomes)).sum(-1)
    if gaussian or draws.shape[0] >= 256:
        cov = exact[1] if exact is not None else np.cov(draws.T)
        ref_cov = np.cov(ref.T)
        cov_err = float(np.linalg.norm(cov - ref_cov) / np.linalg.norm(ref_cov))
    else:
        cov_err = float("nan")
    return {
        "mean_error_avg": float(err.mean()),
        "mean_error": err,
        "sd_ratio": float(np.median(sd / ref_sd)),
        "predictive_tv": float(tv.mean()),
        "cov_error": cov_err,
    }


def _segments(counts, largest: int, smallest: int = 16):
    """``[(start, stop, capacity)]``: the updates between the compared counts, each at the runner's bucket."""
    from inference.history import bucket_capacity

    bounds, start = [], 0
    for stop in counts:
        bounds.append((start, stop, bucket_capacity(stop, smallest=smallest, largest=largest)))
        start = stop
    return bounds


def run_backend_lanes(name: str, options: dict, histories, instance, *, lanes_per_arm: int, counts=ACCURACY_COUNTS, seed: int = 0):
    """Update back-end ``name`` on each arm's history in ``lanes_per_arm`` lanes; beliefs at each count and timings.

    Returns ``({count: belief over (arms * lanes_per_arm) lanes}, [segment timings])``.
    """
    from inference import get_backend
    from inference.backends import keeps_history
    from inference.belief import prior_belief
    from inference.history import resize_histories

    c, f = instance.n_features, instance.n_outcomes
    n_arms = len(histories)
    lanes = n_arms * lanes_per_arm
    contexts = jnp.asarray(np.repeat(np.stack([h.contexts for h in histories]), lanes_per_arm, axis=0))  # (lanes, N, C)
    outcomes = jnp.asarray(np.repeat(np.stack([h.outcomes for h in histories]), lanes_per_arm, axis=0), jnp.int32)
    largest = max(counts)
    batch = keeps_history(name)
    segments = _segments(counts, largest)
    capacity = segments[0][2]
    backend = get_backend(name, **(dict(n_features=c, n_outcomes=f, capacity=capacity) if batch else {}), **options)
    key = jax.random.PRNGKey(seed)
    state = jax.vmap(backend.init, in_axes=(0, None))(jax.random.split(key, lanes), prior_belief(c, f))
    beliefs, timings = {}, []
    for start, stop, capacity in segments:
        if batch:
            state = resize_histories(state, capacity)
            backend = get_backend(name, n_features=c, n_outcomes=f, capacity=capacity, **options)

        def segment(state, keys, xs, os_, backend=backend):
            def step(s, row):
                k, x, o = row
                return jax.vmap(lambda kk, ss, xx, oo: backend.update(kk, ss, xx, oo)[0])(k, s, x, o), None

            rows = (keys, jnp.swapaxes(xs, 0, 1), jnp.swapaxes(os_, 0, 1))
            return jax.lax.scan(step, state, rows)[0]

        keys = jax.vmap(lambda t: jax.random.split(jax.random.fold_in(key, t), lanes))(jnp.arange(start, stop))
        args = (state, keys, contexts[:, start:stop], outcomes[:, start:stop])
        t0 = time.perf_counter()
        compiled = jax.jit(segment).lower(*args).compile()
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        state = jax.block_until_ready(compiled(*args))
        run_s = time.perf_counter() - t0
        timings.append({"start": start, "stop": stop, "capacity": capacity, "compile_s": compile_s, "update_s": run_s / (stop - start)})
        beliefs[stop] = jax.vmap(backend.belief)(state)
    return beliefs, timings, lanes


def _aggregate(per_arm) -> dict:
    """Lane- and arm-averaged measures; the worst coordinate is the worst over arms of the lane-averaged error."""
    flat = [r for arm in per_arm for r in arm]
    return {
        "mean_error_avg": float(np.mean([r["mean_error_avg"] for r in flat])),
        "mean_error_max": float(max(np.max(np.mean([r["mean_error"] for r in arm], axis=0)) for arm in per_arm)),
        "predictive_tv": float(np.mean([r["predictive_tv"] for r in flat])),
    }


def sampling_floor(references, histories, n: int, n_draws: int, repeats: int, n_outcomes: int, seed: int = 0) -> dict:
    """The measures of ``n_draws`` independent draws of the reference itself: what an exact sampler of that size scores.

    ``repeats`` disjoint random subsets per arm (random, not contiguous: the chains' draws are autocorrelated),
    compared with the whole reference and aggregated as the back-ends are.
    """
    rng = np.random.default_rng(seed)
    per_arm = []
    for h in histories:
        ref = references[h.arm, n]
        picks = rng.permutation(ref.draws.shape[0])
        per_arm.append(
            [compare(ref.draws[picks[i * n_draws : (i + 1) * n_draws]], False, ref, h.heldout, n_outcomes) for i in range(repeats)]
        )
    return _aggregate(per_arm)


@with_precision
def bench_accuracy(
    backends,
    *,
    instance=None,
    arms=ACCURACY_ARMS,
    counts=ACCURACY_COUNTS,
    lanes_per_arm: int = 25,
    compared_lanes: int = 4,
    reference_chains: int = 4,
    reference_draws: int = 2000,
    backend_options: dict | None = None,
    progress: bool = False,
    variants: dict | None = None,
    precision: str = "float64",
) -> dict:
    """The accuracy table: per back-end and count, the measures averaged over arms and lanes (the module docstring).

    It computes at ``precision`` (:func:`models.computing_in`; float64 by default, as the CLI), so a call from Python
    matches ``aif-cmab bench --accuracy`` whatever JAX's own default.

    ``lanes_per_arm * len(arms)`` lanes run at once (100 by default, the runner's runs), of which
    ``compared_lanes`` per arm are compared with the reference. ``variants`` (label -> ``(backend, options)``)
    adds rows of other settings of a back-end against the same references (how a default is chosen).
    """
    if instance is None:
        from bandits.scene import default_instance

        instance = default_instance(progress=progress)
    f = instance.n_outcomes
    histories = arm_histories(instance, arms, max(counts))
    references = {}
    for h in histories:
        for n in counts:
            references[h.arm, n] = reference_posterior(h.contexts[:n], h.outcomes[:n], f, chains=reference_chains, draws=reference_draws)
            if progress:
                r = references[h.arm, n]
                print(f"reference arm {h.arm} n {n}: r-hat {r.rhat:.4f}, bulk ESS {r.ess_bulk:.0f}, {r.seconds:.0f} s", flush=True)
    out = {
        "arms": list(arms),
        "counts": list(counts),
        "lanes": lanes_per_arm * len(arms),
        "reference": {
            "chains": reference_chains,
            "draws": reference_draws,
            "max_rhat": max(r.rhat for r in references.values()),
            "min_ess_bulk": min(r.ess_bulk for r in references.values()),
            "divergences": sum(r.divergences for r in references.values()),
            "seconds": sum(r.seconds for r in references.values()),
        },
        "backends": {},
    }
    runs = [(name, name, dict((backend_options or {}).get(name, {}))) for name in backends]
    runs += [(label, name, dict(options)) for label, (name, options) in (variants or {}).items()]
    for label, name, options in runs:
        beliefs, timings, lanes = run_backend_lanes(name, options, histories, instance, lanes_per_arm=lanes_per_arm, counts=counts)
        rows = {}
        for n in counts:
            belief = beliefs[n]
            draws, gaussian = belief_draws(belief, jax.random.PRNGKey(n))
            per_arm = []
            for a, h in enumerate(histories):
                lanes_ = range(a * lanes_per_arm, a * lanes_per_arm + compared_lanes)
                results = [
                    compare(
                        draws[i],
                        gaussian,
                        references[h.arm, n],
                        h.heldout,
                        f,
                        exact=(np.asarray(belief.mean[i]), np.asarray(belief.cov[i])) if gaussian else None,
                    )
                    for i in lanes_
                ]
                per_arm.append(results)
            flat = [r for arm in per_arm for r in arm]
            floor = None if gaussian else sampling_floor(references, histories, n, draws.shape[1], compared_lanes, f)
            rows[str(n)] = {
                **_aggregate(per_arm),
                "floor_mean_error_max": None if floor is None else floor["mean_error_max"],
                "floor_predictive_tv": None if floor is None else floor["predictive_tv"],
                "sd_ratio": float(np.mean([r["sd_ratio"] for r in flat])),
                "cov_error": float(np.mean([r["cov_error"] for r in flat])),
                "draws": int(draws.shape[1]) if not gaussian else None,
            }
        out["backends"][label] = {"options": options, "counts": rows, "timings": timings, "lanes": lanes}
        if progress:
            print("\n".join(_rows(label, out["backends"][label])), flush=True)
    return out


@with_precision
def run_accuracy_bench(backends=None, *, quick: bool = False, progress: bool = False, precision: str = "float64") -> dict:
    """``aif-cmab bench --accuracy``: :func:`bench_accuracy` for ``backends`` (all registered by default) with the machine.

    ``quick`` shrinks it to a smoke test (arms 0 and 3, n = 5 and 20, 8 lanes, 2 x 500 reference draws); its numbers
    are not the benchmark's.
    """
    from evaluation.bench import machine_info
    from inference.backends import available_backends

    backends = tuple(backends or available_backends())
    sizes = dict(arms=(0, 3), counts=(5, 20), lanes_per_arm=4, compared_lanes=2, reference_chains=2, reference_draws=500) if quick else {}
    result = bench_accuracy(backends, progress=progress, precision=precision, **sizes)
    result["machine"] = machine_info()
    result["quick"] = bool(quick)
    return result


#: Two measures this close are one number computed twice (vi's held covariance is laplace-batch's, by another path).
EQUAL_RTOL = 1e-6


def accuracy_verdicts(result: dict) -> dict:
    """``{backend: note}``: the accurate back-end's targets at every count, and vi against laplace-batch on every measure."""
    notes = {}
    backends = result["backends"]
    if ACCURATE_BACKEND in backends:
        rows = backends[ACCURATE_BACKEND]["counts"].values()
        worst = {k: max(r[k] for r in rows) for k in ACCURATE_TARGETS}
        notes[ACCURATE_BACKEND] = ", ".join(
            f"{k} <= {v:g}: {'met' if worst[k] <= v else 'missed'} (worst {worst[k]:.3f})" for k, v in ACCURATE_TARGETS.items()
        )
    if "vi" in backends and "laplace-batch" in backends:
        worse = []
        for n, row in backends["vi"]["counts"].items():
            base = backends["laplace-batch"]["counts"][n]
            for k in ("mean_error_avg", "mean_error_max", "predictive_tv", "cov_error"):
                if row[k] > base[k] * (1 + EQUAL_RTOL):
                    worse.append(f"{k} at n={n}")
            if abs(np.log(row["sd_ratio"])) > abs(np.log(base["sd_ratio"])) * (1 + EQUAL_RTOL) + 1e-12:
                worse.append(f"sd_ratio at n={n}")
        notes["vi"] = "as accurate as laplace-batch on every measure: " + ("met" if not worse else "missed (" + ", ".join(worse) + ")")
    return notes


def _rows(name: str, b: dict) -> list:
    """One line per count of back-end ``name``'s entry ``b``."""
    lines = []
    for timing, (n, row) in zip(b["timings"], b["counts"].items(), strict=True):
        lines.append(
            f"{name:<14} {n:>4} {row['mean_error_avg']:>12.3f} {row['mean_error_max']:>6.3f} {row['sd_ratio']:>8.3f} "
            f"{row['predictive_tv']:>8.4f} {row['cov_error']:>8.3f} {timing['update_s']:>9.3f} {timing['compile_s']:>7.1f}s  "
            + ("" if row["floor_predictive_tv"] is None else f"{row['floor_mean_error_max']:.3f}, {row['floor_predictive_tv']:.4f}")
        )
    return lines


def format_accuracy(result: dict) -> str:
    """The accuracy table as text, one row per back-end and count, the verdicts below."""
    from evaluation.bench import machine_line

    ref = result["reference"]
    lines = [machine_line(result["machine"])] if "machine" in result else []
    lines += [
        f"accuracy against long NUTS ({ref['chains']} x {ref['draws']} draws; max r-hat {ref['max_rhat']:.4f}, "
        f"min bulk ESS {ref['min_ess_bulk']:.0f}, {ref['divergences']} divergences), arms {result['arms']}, {result['lanes']} lanes",
        f"{'back-end':<14} {'n':>4} {'mean err avg':>12} {'max':>6} {'sd ratio':>8} {'pred TV':>8} {'cov err':>8} {'s/update':>9} "
        f"{'compile':>8}  floor of as many iid draws (max, TV)",
    ]
    for name, b in result["backends"].items():
        lines += _rows(name, b)
    for name, note in accuracy_verdicts(result).items():
        lines.append(f"{name}: {note}")
    return "\n".join(lines)
