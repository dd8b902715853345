r"""Each pair at its own best precision: tune gamma on other draws, evaluate on the analysis' draws.

The paper chose :math:`\gamma = 30` "after initial trials" with its Laplace
pair, so at that gamma every other pair is compared at a precision tuned for
another. Here every pair gets the same principle:

1. **Tuning.** Every (back-end, approximation) pair runs the regret
   experiment at every :math:`\gamma` of the grid on the *tuning draws*
   (seed ``seed + TUNING_SEED_OFFSET``: other contexts and outcomes than the
   evaluation's).
2. **Selection.** A pair's best gamma is the one of least mean final regret
   over the tuning runs.
3. **Evaluation.** The pair runs at its best gamma on the analysis' own draws
   (seed ``seed``, the draws of every other pair), so its regret can be
   compared, paired run by run, with any other pair's at its own best gamma,
   free of the selection's optimism.
"""

import numpy as np

#: Added to the analysis' seed for the tuning runs.
TUNING_SEED_OFFSET = 1000


def check_gamma_grid(grid) -> tuple:
    """The grid as a tuple of floats; a non-finite or non-positive value is a ``ValueError`` naming it."""
    values = tuple(float(g) for g in grid)
    bad = [g for g in values if not np.isfinite(g) or g <= 0]
    if bad:
        raise ValueError(f"gamma grid values must be finite and > 0, got {', '.join(map(str, bad))}")
    if len(set(values)) != len(values):
        raise ValueError(f"gamma grid has repeated values: {', '.join(map(str, values))}")
    return values


def best_gamma(grid_regret: np.ndarray, gammas) -> tuple[np.ndarray, np.ndarray]:
    """Per pair, the gamma of least mean tuning regret and its index.

    ``grid_regret`` is (backend, approximation, gamma, run); ties go to the
    first (smallest index) gamma.
    """
    mean = np.nanmean(np.asarray(grid_regret, float), axis=-1)
    index = np.argmin(mean, axis=-1)
    return np.asarray(gammas, float)[index], index


def run_gamma_grid(run_pair, backends, approximations, gammas, seed: int, main_gamma: float, main_records: dict, bar=None) -> dict:
    """The three steps of the module docstring.

    Parameters
    ----------
    run_pair : ``(backend, approximation, gamma, seed) -> record`` (a dict with
        ``final_regret`` (R,) and the exploration measures), checkpointed by the caller.
    backends, approximations : the pairs.
    gammas : the grid (checked by :func:`check_gamma_grid`).
    seed : the analysis' seed (evaluation draws); tuning uses ``seed + TUNING_SEED_OFFSET``.
    main_gamma, main_records : the analysis' own gamma and its records per (backend, approximation),
        reused when a pair's best gamma is the main one.

    Returns
    -------
    dict with ``grid_regret`` (b, a, gamma, R) on the tuning draws, ``best_gamma`` (b, a),
    ``best_gamma_regret`` (b, a, R) on the evaluation draws, and ``best_gamma_records`` (the
    evaluation records per pair).
    """
    gammas = check_gamma_grid(gammas)
    tuning = {}
    for b in backends:
        for a in approximations:
            for g in gammas:
                tuning[b, a, g] = run_pair(b, a, g, seed + TUNING_SEED_OFFSET)["final_regret"]
                if bar is not None:
                    bar.update(1)
    grid = np.stack([np.stack([np.stack([tuning[b, a, g] for g in gammas]) for a in approximations]) for b in backends])
    best, _ = best_gamma(grid, gammas)
    records = {}
    for i, b in enumerate(backends):
        for j, a in enumerate(approximations):
            g = float(best[i, j])
            records[b, a] = main_records[b, a] if np.isclose(g, main_gamma) and (b, a) in main_records else run_pair(b, a, g, seed)
            if bar is not None:
                bar.update(1)
    evaluation = np.stack([np.stack([records[b, a]["final_regret"] for a in approximations]) for b in backends])
    return {"grid_regret": grid, "best_gamma": best, "best_gamma_regret": evaluation, "best_gamma_records": records}
