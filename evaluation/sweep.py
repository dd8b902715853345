"""Sweeps: grids of experiments as tasks, in-process or on Dask, resumable and losing nothing.

Spec (TOML)
    ``name`` (str), ``retries`` (int, default 2), ``[base]`` (settings shared by
    every cell) and one or more ``[[grid]]`` blocks, each a table of lists
    whose Cartesian product is a set of cells; the sweep is the union of the
    blocks. Parameters: ``scenario``, ``policy``, ``backend``, ``mode``,
    ``seed``, ``n_runs``, ``n_steps``, ``instance`` (``cuprite``, ``gaussian`` or
    an instance file) and the hyperparameters of the policy (``epsilon``,
    ``tau``, ``c``, ``gamma``, ...).

Cells
    Each cell is one task: one policy on one scenario with one set of
    settings. It writes ``cell-<hash>.nc`` atomically (temporary name, then
    rename), the hash being SHA-256 of the cell's *identity*: its canonical
    JSON configuration together with the content it runs on (a digest of the
    resolved scenario, of the instance file when it is one, and the package
    version; :func:`cell_identity`). A cell whose file opens and carries its
    own identity is complete and skipped, so re-running a sweep resumes it;
    an edited scenario or instance file, or another aif-cmab, makes new
    cells (its folder is then another sweep's); an unreadable or foreign
    file is recomputed. A cell that raises is retried ``retries``
    times, then recorded as ``failed-<hash>.json`` with its error, and the
    others go on. The folder's ``sweep.json`` names the sweep; a folder of
    another sweep is refused.

Execution
    In-process by default; ``workers=N`` starts a ``dask.distributed.LocalCluster``
    of N single-threaded worker processes; ``scheduler=ADDRESS`` uses an existing
    cluster. Dask reruns the tasks of a worker that dies; every cell's result
    is on disk the moment it finishes.
"""

import dataclasses
import hashlib
import itertools
import json
import time
import traceback
from pathlib import Path

import xarray as xr

from bandits.files import write_json
from bandits.policies import POLICIES, policy_class

RUN_PARAMETERS = ("scenario", "policy", "backend", "mode", "seed", "n_runs", "n_steps", "instance")
CELL_ATTR = "sweep_cell"


def _policy_parameters() -> dict:
    return {name: {f.name for f in dataclasses.fields(policy_class(name))} for name in POLICIES}


def load_spec(path) -> dict:
    """Read and check a sweep spec; returns ``{"name", "retries", "base", "grid": [blocks]}``.

    Raises
    ------
    ValueError
        For a missing file, an empty grid, an empty value list, an unknown
        parameter, a hyperparameter that the cell's policy does not have,
        ``retries`` that is not an integer >= 0, or two cells that are one run.
    """
    from evaluation.scenarios import read_toml

    path = Path(path)
    raw = read_toml(path, "sweep spec")
    unknown = set(raw) - {"name", "retries", "base", "grid", "description"}
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}")
    blocks = raw.get("grid") or []
    if isinstance(blocks, dict):
        blocks = [blocks]
    if not blocks or not any(blocks):
        raise ValueError(f"{path}: the grid is empty; add a [[grid]] block of lists")
    from inference.validation import check_count

    spec = {
        "name": str(raw.get("name", path.stem)),
        "retries": check_count(raw.get("retries", 2), f"{path}: retries", minimum=0),  # -1 ran no cell and said so nowhere
        "base": dict(raw.get("base", {})),
        "grid": [dict(b) for b in blocks],
    }
    first_of = {}  # a cell's configuration -> its number: a repeated value ran one file and counted it twice
    for i, cell in enumerate(expand(spec)):
        swept = ", ".join(f"{k}={cell[k]!r}" for k in cell["_swept"])
        check_cell(cell, where=f"{path}: cell {i + 1} ({swept})")
        config = json.dumps(cell_config(cell), sort_keys=True, default=str)
        if config in first_of:
            raise ValueError(f"{path}: cell {i + 1} ({swept}) is cell {first_of[config]}'s run again; list each value once")
        first_of[config] = i + 1
    return spec


def expand(spec: dict) -> list[dict]:
    """Every cell of the spec (base settings overridden by each block's values), in a fixed order."""
    cells = []
    for b, block in enumerate(spec["grid"]):
        for key, values in block.items():
            if not isinstance(values, list) or not values:
                raise ValueError(f"grid block {b + 1}: {key} must be a non-empty list")
        keys = list(block)
        for values in itertools.product(*(block[k] for k in keys)):
            cell = dict(spec["base"])
            cell.update(zip(keys, values))
            cell["_block"] = b
            cell["_swept"] = keys
            cells.append(cell)
    return cells


def check_cell(cell: dict, where: str = "sweep") -> None:
    """Refuse unknown parameters and hyperparameters foreign to the cell's policy."""
    if "policy" not in cell:
        raise ValueError(f"{where}: every cell needs a policy (in [base] or a grid block)")
    policy = cell["policy"]
    hyper = _policy_parameters()
    if policy not in hyper:
        raise ValueError(f"{where}: unknown policy {policy!r}; choose from {', '.join(POLICIES)}")
    for key in cell:
        if key.startswith("_") or key in RUN_PARAMETERS:
            continue
        if key not in set().union(*hyper.values()):
            raise ValueError(f"{where}: unknown parameter {key!r}; known: {', '.join(RUN_PARAMETERS)} and policy hyperparameters")
        if key not in hyper[policy]:
            raise ValueError(f"{where}: policy {policy} has no hyperparameter {key!r} ({', '.join(sorted(hyper[policy]))})")
    from bandits.environment import check_mode
    from bandits.policies import make_policy
    from evaluation.scenarios import get_scenario
    from inference.backends import check_backend
    from inference.validation import check_count, check_seed

    try:  # the values too, before any cell runs
        make_policy(policy, **{k: v for k, v in cell.items() if k in hyper[policy]})
        for key in ("n_runs", "n_steps"):
            if key in cell:
                check_count(cell[key], key)
        if "seed" in cell:
            check_seed(cell["seed"])
        if "backend" in cell:
            check_backend(cell["backend"])
        if "mode" in cell:
            check_mode(cell["mode"])
        if "scenario" in cell:
            get_scenario(cell["scenario"])
        instance = str(cell.get("instance", "cuprite"))
        if instance not in ("cuprite", "gaussian") and not Path(instance).exists():
            raise ValueError(f"no such instance file: {instance} (or cuprite, gaussian)")
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: {err}") from None


def cell_config(cell: dict) -> dict:
    """The cell's configuration without bookkeeping keys."""
    return {k: v for k, v in cell.items() if not k.startswith("_")}


def _file_digest(path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(2**20), b""):
            digest.update(block)
    return digest.hexdigest()[:16]


def cell_identity(cell: dict) -> dict:
    """The configuration of ``cell`` and the content it runs on: what a finished cell file must match.

    ``content`` holds SHA-256 digests (16 hex digits) of the resolved
    scenario (its every field, wherever it came from: a packaged name, a
    folder in ``$AIF_CMAB_SCENARIOS`` or a file), of the instance file when
    the cell names one, and the aif-cmab version.
    """
    from importlib import metadata

    from evaluation.scenarios import get_scenario

    config = cell_config(cell)
    scenario = get_scenario(config.get("scenario", "stationary"))
    content = {"scenario": hashlib.sha256(repr(scenario).encode()).hexdigest()[:16], "aif_cmab": metadata.version("aif-cmab")}
    instance = str(config.get("instance", "cuprite"))
    if instance not in ("cuprite", "gaussian"):
        content["instance"] = _file_digest(instance)
    return {**config, "content": content}


def cell_hash(cell: dict) -> str:
    """16 hex digits of SHA-256 over the canonical JSON of the cell's identity (:func:`cell_identity`)."""
    return hashlib.sha256(json.dumps(cell_identity(cell), sort_keys=True).encode()).hexdigest()[:16]


def cell_path(out_dir, cell: dict) -> Path:
    """The netCDF file of ``cell`` in ``out_dir``: named by the hash of its configuration (:func:`cell_hash`)."""
    return Path(out_dir) / f"cell-{cell_hash(cell)}.nc"


def is_complete(path: Path, cell: dict) -> bool:
    """The file opens as netCDF and carries this cell's configuration."""
    if not path.exists():
        return False
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            return json.loads(ds.attrs.get(CELL_ATTR, "null")) == cell_identity(cell)
    except Exception:  # a truncated or foreign file is recomputed
        return False


def run_cell(cell: dict, out_dir: str) -> str:
    """Run one cell and write its file atomically; returns the path. Top level, so Dask can ship it."""
    from bandits.policies import make_policy
    from bandits.scene.default import resolve_instance
    from evaluation.experiment import run_scenario
    from evaluation.results import write_netcdf
    from inference.compilation_cache import enable_compilation_cache

    enable_compilation_cache()  # a worker process compiles a shape once; later cells of it read the cache

    config = cell_config(cell)
    hyper = {k: v for k, v in config.items() if k not in RUN_PARAMETERS}
    policy = config["policy"]
    ds = run_scenario(
        config.get("scenario", "stationary"),
        policies={policy: make_policy(policy, **hyper)},
        n_runs=config.get("n_runs"),
        n_steps=config.get("n_steps"),
        mode=config.get("mode"),
        seed=config.get("seed"),
        backend=config.get("backend"),
        instance=resolve_instance(config.get("instance", "cuprite")),
        progress=False,
    )
    swept = {k: config[k] for k in cell.get("_swept", []) if k != "policy"}
    ds = ds.expand_dims({k: [v] for k, v in swept.items()})
    ds.attrs[CELL_ATTR] = json.dumps(cell_identity(cell), sort_keys=True)
    ds.attrs["sweep_block"] = int(cell.get("_block", 0))
    return str(write_netcdf(ds, cell_path(out_dir, cell)))


def _claim_folder(out_dir: Path, spec: dict) -> None:
    manifest = out_dir / "sweep.json"
    ident = {"name": spec["name"], "cells": sorted(cell_hash(c) for c in expand(spec))}
    if manifest.exists():
        old = json.loads(manifest.read_text())
        if old.get("cells") != ident["cells"]:
            raise ValueError(
                f"{out_dir} holds files of another sweep ({old.get('name')!r}), or of this one before its scenario, instance "
                "file or aif-cmab version changed; choose an empty folder"
            )
    else:
        stray = [p.name for p in out_dir.glob("cell-*.nc")]
        if stray:
            raise ValueError(f"{out_dir} holds cell files but no sweep.json; choose an empty folder")
        write_json(manifest, ident)


def _record_failure(out_dir: Path, cell: dict, error: str) -> None:
    write_json(out_dir / f"failed-{cell_hash(cell)}.json", {"cell": cell_config(cell), "error": error})


def run_sweep(
    spec: dict, out_dir, *, workers: int | None = None, scheduler: str | None = None, progress: bool = True, timeout: float = 10.0
) -> dict:
    """Run every incomplete cell; returns ``{"done", "skipped", "failed", "seconds"}`` (lists of hashes).

    Raises
    ------
    ValueError
        If the folder belongs to another sweep or the scheduler cannot be reached within ``timeout`` s.
    """
    from tqdm.auto import tqdm

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _claim_folder(out_dir, spec)
    t0 = time.perf_counter()
    cells = expand(spec)
    todo = [c for c in cells if not is_complete(cell_path(out_dir, c), c)]
    summary = {"done": [], "skipped": [cell_hash(c) for c in cells if c not in todo], "failed": []}
    for c in todo:
        failed = out_dir / f"failed-{cell_hash(c)}.json"
        if failed.exists():
            failed.unlink()
    bar = tqdm(total=len(todo), desc=f"sweep {spec['name']}", unit="cell", disable=not progress)
    if workers is None and scheduler is None:
        for cell in todo:
            for attempt in range(spec["retries"] + 1):
                try:
                    run_cell(cell, str(out_dir))
                    summary["done"].append(cell_hash(cell))
                    break
                except Exception:
                    if attempt == spec["retries"]:
                        _record_failure(out_dir, cell, traceback.format_exc())
                        summary["failed"].append(cell_hash(cell))
            bar.update()
    else:
        _run_on_dask(todo, out_dir, spec["retries"], workers, scheduler, timeout, bar, summary, progress)
    bar.close()
    summary["seconds"] = time.perf_counter() - t0
    return summary


def _run_on_dask(todo, out_dir, retries, workers, scheduler, timeout, bar, summary, progress):
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout=f"{timeout}s")
            except (OSError, TimeoutError) as err:
                raise ValueError(f"cannot reach the Dask scheduler {scheduler} within {timeout:g} s: {err}") from None
        else:
            cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, dashboard_address=":0")
            client = Client(cluster)
        if progress and client.dashboard_link:
            print(f"Dask dashboard: {client.dashboard_link}")
        futures = {
            client.submit(run_cell, cell, str(out_dir), retries=retries, pure=False, key=f"cell-{cell_hash(cell)}"): cell for cell in todo
        }
        for future in as_completed(futures):
            cell = futures[future]
            try:
                future.result()
                summary["done"].append(cell_hash(cell))
            except Exception as err:  # noqa: BLE001  (a cell's failure must not stop the sweep)
                _record_failure(out_dir, cell, f"{type(err).__name__}: {err}")
                summary["failed"].append(cell_hash(cell))
            bar.update()
        client.close()
    finally:
        if cluster is not None:
            cluster.close()


def combine(out_dir) -> xr.DataTree:
    """All complete cells of the folder's sweep as a DataTree: one group per grid block, a dimension per swept parameter.

    Only the cells that the folder's ``sweep.json`` lists are read; any other
    ``cell-*.nc`` (a foreign or stale file) is left out and named in the
    tree's ``skipped_files`` attribute.

    Within a block the cells form a Cartesian grid, so each group is one
    Dataset with dims ``(<swept parameters>, run, step, arm, outcome)``.
    Each cell file stores its swept values as length-1 dimensions, so one
    block's files also combine with ``xarray.open_mfdataset(files, combine="by_coords")``.
    """
    out_dir = Path(out_dir)
    manifest = out_dir / "sweep.json"
    if not manifest.exists():
        raise ValueError(f"{out_dir} is not a sweep folder (no sweep.json)")
    listed = set(json.loads(manifest.read_text()).get("cells", []))
    groups, skipped = {}, []
    for path in sorted(out_dir.glob("cell-*.nc")):
        if path.stem.removeprefix("cell-") not in listed:
            skipped.append(path.name)
            continue
        with xr.open_dataset(path, engine="netcdf4") as ds:
            groups.setdefault(int(ds.attrs.get("sweep_block", 0)), []).append(ds.load())
    if not groups:
        raise ValueError(f"{out_dir} holds no finished cell")
    tree = {}
    for block, items in sorted(groups.items()):
        combined = xr.combine_by_coords(items, data_vars="all", combine_attrs="drop_conflicts", join="outer")
        tree[f"block{block}"] = combined
    out = xr.DataTree.from_dict(tree)
    out.attrs["skipped_files"] = ", ".join(skipped)
    return out
