"""A user's own log as CSV, converted to a decision log (:mod:`bandits.decision_log`).

One row per decision *and site* (long format), since the EFE of the sites
not chosen needs their contexts too:

==============  =========================================================================
column          meaning
==============  =========================================================================
``run``         optional: the episode (default 0)
``step``        the decision's index within its run (0, 1, ...)
``site``        the site (an index 0..K-1, or a name)
``chosen``      1 on the row of the site chosen at that step, else 0
``outcome``     the label observed at the chosen site (an index or a name); empty elsewhere
``propensity``  optional: the behaviour's probability of this site at this step
``target``      optional: the label preferred at this step (or ``--target``)
``x0`` ...      the context's features, in order (columns whose names start with ``x``)
==============  =========================================================================

Every run must have every step from 0 and every site at each step, with
exactly one chosen site, its outcome on that row only, and one target per
step; a missing, repeated or malformed cell is refused by its line.
"""

import csv

import numpy as np
import pandas as pd

from bandits.decision_log import make_log
from bandits.preferences import target_preference
from inference.validation import repeated

REQUIRED = ("step", "site", "chosen", "outcome")


def _as_index(values, names: list[str], what: str) -> np.ndarray:
    """Indices from a column of indices or names."""
    out = []
    for v in values:
        s = str(v).strip()
        if s in names:
            out.append(names.index(s))
        elif s.lstrip("-").isdigit():
            out.append(int(s))
        else:
            raise ValueError(f"unknown {what} {s!r}; known: {', '.join(names)}")
    return np.asarray(out, dtype=np.int64)


def _check_numbers(df, column: str, where: str) -> None:
    """Refuse a feature column with a cell that is empty, not a number or not finite, naming its line."""
    values = pd.to_numeric(df[column], errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        cell = df[column].iloc[row]
        shown = "empty (or nan)" if pd.isna(cell) else repr(str(cell))
        raise ValueError(f"{where}, line {row + 2}: context {column} is {shown}, not a finite number")
    df[column] = values


def _read_table(path):
    """``(path, table, feature columns)`` of the CSV at ``path``, refusing an unreadable file, no rows, a missing column."""
    from bandits.files import check_input_path

    path = check_input_path(path, what="CSV log")
    try:
        # label columns as text: with the empty outcome cells of the sites not chosen, pandas read indices as floats ("1.0")
        df = pd.read_csv(path, skipinitialspace=True, dtype={"outcome": str, "target": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not a readable CSV ({str(err).splitlines()[0]})") from None
    where = f"{path}"
    with open(path, newline="", encoding="utf-8", errors="replace") as fh:  # pandas renames a repeated column "x0.1"
        header = [name.strip() for name in next(csv.reader(fh), [])]
    twice = repeated(header)
    if twice:
        raise ValueError(f"{where}: column(s) {', '.join(twice)} appear more than once in the header")
    if df.empty:
        raise ValueError(f"{where}: the CSV has a header but no rows")
    missing = [c for c in REQUIRED if c not in df.columns]
    if missing:
        raise ValueError(f"{where}: missing column(s) {', '.join(missing)}; a CSV log needs {', '.join(REQUIRED)} and x0, x1, ...")
    features = [c for c in df.columns if str(c).startswith("x")]
    if not features:
        raise ValueError(f"{where}: no context column (names starting with x: x0, x1, ...)")
    return path, df, features


def _check_grid(df, n_sites: int, where: str):
    """``(runs, n_steps)``, with the steps made integers, once every (run, step, site) is found exactly once."""
    step = pd.to_numeric(df["step"], errors="coerce")
    not_integer = (step.isna() | (step != step.round())).to_numpy()
    if not_integer.any():
        row = int(np.flatnonzero(not_integer)[0])
        raise ValueError(f"{where}, line {row + 2}: step {str(df['step'].iloc[row])!r} is not an integer")
    df["step"] = step.astype(np.int64)
    runs, steps = sorted(df["run"].unique()), sorted(int(s) for s in df["step"].unique())
    n_runs, n_steps = len(runs), len(steps)
    if steps != list(range(n_steps)):
        raise ValueError(f"{where}: steps must run 0, 1, ..., {n_steps - 1} in every run, found {steps[:5]}...")
    cell = df.groupby(["run", "step", "site_index"]).size()
    if len(cell) != n_runs * n_steps * n_sites or cell.max() > 1:
        raise ValueError(
            f"{where}: every (run, step, site) must appear exactly once; found {len(df)} rows for {n_runs} x {n_steps} x {n_sites}"
        )
    return runs, n_steps


def log_from_csv(path, *, labels, target=None, p_target: float = 0.8, behaviour: str = "csv", horizon: int | None = None):
    """Read the CSV at ``path`` (module docstring) into a checked decision log.

    Parameters
    ----------
    path : str or Path
    labels : sequence of str
        The F label names, in the model's order.
    target : str or int, optional
        The preferred label at every step, when the CSV has no ``target`` column.
    p_target : float
        The preference's probability on the target (the rest shared equally).
    behaviour : str
        The behaviour policy's label, stored in the log.
    horizon : int, optional

    Raises
    ------
    ValueError
        One line naming the problem: no rows, a missing column, no feature
        column, a context cell that is empty, not a number or not finite (by
        its line in the file), a step that is not an integer, a missing or
        repeated (run, step, site), not one chosen site per step, an outcome
        missing at the chosen site or given at another, a target that differs
        between the rows of one step, an unknown label or site, no target.
    """
    path, df, features = _read_table(path)
    where = f"{path}"
    labels = [str(x) for x in labels]
    if "run" not in df.columns:
        df["run"] = 0
    raw = df["site"].astype(str).str.strip()
    if raw.str.fullmatch(r"\d+").all():  # indices
        df["site_index"], site_names = raw.astype(int), None
        n_sites = int(df["site_index"].max()) + 1
    else:  # names, in the order they first appear
        site_names = list(dict.fromkeys(raw))
        df["site_index"], n_sites = raw.map({n: i for i, n in enumerate(site_names)}), len(site_names)
    for column in features:
        _check_numbers(df, column, where)
    runs, n_steps = _check_grid(df, n_sites, where)
    n_runs = len(runs)
    df = df.sort_values(["run", "step", "site_index"])
    df["run_index"] = df["run"].map({r: i for i, r in enumerate(runs)})
    shape = (n_runs, n_steps, n_sites)
    chosen = df["chosen"].to_numpy().reshape(shape)
    if not np.isin(chosen, (0, 1)).all() or np.any(chosen.sum(-1) != 1):
        raise ValueError(f"{where}: 'chosen' must be 0 or 1 with exactly one chosen site per (run, step)")
    choice = chosen.argmax(-1)
    outcome_given = df["outcome"].notna() & (df["outcome"].astype(str).str.strip() != "")
    for bad, what in (
        (outcome_given & (df["chosen"] == 0), "gives an outcome at a site not chosen (leave it empty there)"),
        (~outcome_given & (df["chosen"] == 1), "has no outcome at the chosen site"),
    ):
        if bad.any():
            raise ValueError(f"{where}, line {int(bad[bad].index.min()) + 2}: the row {what}")
    targets_per_step = df.groupby(["run", "step"])["target"].nunique(dropna=False) if "target" in df.columns else None
    if targets_per_step is not None and (targets_per_step > 1).any():
        run, step = targets_per_step[targets_per_step > 1].index[0]
        raise ValueError(f"{where}: the target differs between the rows of run {run}, step {step}; one preference holds per decision")
    picked = df[df["chosen"] == 1]
    observed = _as_index(picked["outcome"], labels, "label").reshape(n_runs, n_steps)
    contexts = df[features].to_numpy(dtype=float).reshape(shape + (len(features),))
    if "target" in df.columns:
        targets = _as_index(picked["target"], labels, "target label").reshape(n_runs, n_steps)
    elif target is not None:
        targets = np.full((n_runs, n_steps), _as_index([target], labels, "target label")[0])
    else:
        raise ValueError(f"{where}: no target: give the CSV a 'target' column or pass the preferred label (--target)")
    if targets.min() < 0 or targets.max() >= len(labels):
        raise ValueError(f"target labels must be in 0..{len(labels) - 1}")
    table = np.stack([target_preference(t, len(labels), p_target) for t in range(len(labels))])
    propensity = df["propensity"].to_numpy(dtype=float).reshape(shape) if "propensity" in df.columns else None
    return make_log(
        contexts,
        choice,
        observed,
        table[targets],
        label_names=labels,
        arm_names=site_names,
        propensity=propensity,
        behaviour=behaviour,
        horizon=horizon,
        attrs={"source": str(path), "p_target": float(p_target)},
    )


def log_to_csv(log, path) -> None:
    """Write a decision log in the CSV form this module reads (for exchange; round-trips with :func:`log_from_csv`)."""
    from bandits.files import write_text

    n_runs, n_steps, n_arms, n_features = log["contexts"].shape
    r, t, k = np.meshgrid(np.arange(n_runs), np.arange(n_steps), np.arange(n_arms), indexing="ij")
    choice = log["choice"].values
    chosen = (choice[..., None] == k).astype(int)
    labels = np.asarray(log["outcome"].values)
    outcome = np.where(chosen == 1, labels[np.broadcast_to(log["observed"].values[..., None], chosen.shape)], "")
    frame = {
        "run": r.ravel(),
        "step": t.ravel(),
        "site": np.asarray(log["arm"].values)[k.ravel()],
        "chosen": chosen.ravel(),
        "outcome": outcome.ravel(),
        "target": labels[np.broadcast_to(log["target"].values[..., None], chosen.shape)].ravel(),
    }
    if int(log.attrs.get("has_propensity", 0)):
        frame["propensity"] = log["propensity"].values.ravel()
    for c in range(n_features):
        frame[f"x{c}"] = log["contexts"].values[..., c].ravel()
    write_text(path, pd.DataFrame(frame).to_csv(index=False))
