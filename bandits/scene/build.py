"""The offline pipeline: scene -> bandit instance.

Steps, each a function of its own module:

1. invalid mask: missing spectra or missing labels (:func:`bandits.scene.format.valid_pixels`);
2. band selection to the 97-band grid when the scene has other bands (:func:`bandits.scene.bands.match_bands`);
3. PCA to ``n_components`` fitted on all valid pixels in one chunked pass (:func:`bandits.scene.pca.fit_pca`);
4. label clustering fine -> 14 classes (:func:`bandits.scene.labels.cluster_labels`);
5. site selection (:func:`bandits.scene.sites.choose_sites`: mission targets first, then label
   diversity; or given windows checked by :func:`~bandits.scene.sites.check_sites`);
6. per-site datasets: the PCA scores and classes of each site's valid pixels;
7. ground truth Theta*_k by softmax regression (:func:`bandits.scene.ground_truth.fit_softmax_regression`).

The result is an instance Dataset (netCDF): ``theta (arm, coef, outcome)``,
``contexts (arm, pixel, feature)`` (NaN padding), ``labels (arm, pixel)`` (-1
padding), ``n_pixels (arm)``, ``pixel_y``/``pixel_x (arm, pixel)`` (scene
coordinates of each context), ``train_accuracy``/``test_accuracy (arm)``,
``confusion (arm, true_class, predicted_class)``, ``explained_variance_ratio
(component)`` (all components), the PCA model (``pca_mean (band)``,
``pca_components (feature, band)``), the site windows (``site_y0``,
``site_x0``, ``site_height``, ``site_width (arm)``) and the provenance in attrs.
"""

import json
import time
from importlib import metadata
from pathlib import Path
from typing import NamedTuple

import numpy as np
import xarray as xr

from bandits.files import cache_dir
from bandits.instance import MINERAL_CLASSES, BanditInstance
from bandits.netcdf import check_format, format_stamp, open_netcdf, write_netcdf
from bandits.scene.format import valid_pixels, validate_scene
from bandits.scene.ground_truth import fit_softmax_regression
from bandits.scene.labels import cluster_labels, read_cluster_map
from bandits.scene.pca import fit_pca, scene_blocks
from bandits.scene.sites import SITE_SHAPE, Site, check_sites, choose_sites, target_classes
from models import with_precision


def select_scene_bands(scene: xr.Dataset, wavelengths=None) -> xr.Dataset:
    """The scene restricted to the bands nearest ``wavelengths`` (default: the 97-band grid).

    A scene already on that grid is returned as it is. The cube stays lazy.
    """
    from bandits.scene.bands import load_endmembers, match_bands

    targets = load_endmembers().wavelength if wavelengths is None else np.asarray(wavelengths, float)
    have = scene["wavelength"].values
    if have.size == targets.size and np.allclose(have, targets, atol=0.5):
        return scene
    fwhm = scene["fwhm"].values if "fwhm" in scene else None
    bands = match_bands(have, np.ones(have.size, bool), targets, fwhm=fwhm)
    return scene.isel(band=bands)


@with_precision
def build_instance(
    scene: xr.Dataset,
    *,
    n_sites: int = 10,
    sites: list[Site] | None = None,
    site_size: tuple[int, int] = SITE_SHAPE,
    n_components: int = 8,
    cluster_map: dict | None = None,
    min_valid: int = 1000,
    min_valid_fraction: float = 0.9,
    n_steps: int = 4000,
    batch_size: int = 1024,
    learning_rate: float = 0.05,
    seed: int = 0,
    progress: bool = False,
    targets=(),
    site_rule: str = "targets",
    precision: str = "float64",
) -> xr.Dataset:
    """Run the pipeline (module docstring) and return the instance Dataset.

    ``targets`` (class names, such as ``("pyrophyllite", "kaolinite")``) are
    the mission targets that the ``"targets"`` site rule reserves a site for
    first (:func:`bandits.scene.sites.choose_sites`); ``site_rule="entropy"``
    ignores them. The fit runs at ``precision`` (:func:`models.computing_in`).

    Raises
    ------
    ValueError
        For sites that overlap, leave the scene or hold fewer than
        ``min_valid`` valid pixels, for a cluster map that misses a fine
        label of the scene, for a target that is not a class (the message
        lists them), more targets than sites, or a target the map holds in
        no window.
    """
    target_index = target_classes(targets, MINERAL_CLASSES)
    t0 = time.perf_counter()
    timings = {}
    scene, valid, classes = scene_classes(scene, cluster_map)
    timings["mask_and_clusters"] = time.perf_counter() - t0

    t = time.perf_counter()
    pca = fit_pca(scene_blocks(scene["reflectance"].variable, valid, progress=progress), n_components)
    timings["pca"] = time.perf_counter() - t

    t = time.perf_counter()
    rule_text = "given windows"
    if sites is None:
        sites, rule_text = place_sites(valid, classes, n_sites, site_size, min_valid_fraction, targets, target_index, site_rule)
    check_sites(sites, valid.shape, valid, min_valid=min_valid)
    pools = site_pools(scene, sites, valid, classes, pca, n_components)
    timings["sites"] = time.perf_counter() - t

    t = time.perf_counter()
    fit = fit_softmax_regression(
        np.nan_to_num(pools.contexts),
        np.maximum(pools.labels, 0),
        pools.n_pixels,
        len(MINERAL_CLASSES),
        n_steps=n_steps,
        batch_size=batch_size,
        learning_rate=learning_rate,
        seed=seed,
    )
    timings["softmax_regression"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0

    pipeline = {
        "n_components": n_components,
        "site_size": list(site_size),
        "min_valid": min_valid,
        "min_valid_fraction": min_valid_fraction,
        "site_rule": rule_text,
        "targets": list(targets),
        "softmax_regression": {
            "optimizer": "optax.adam",
            "learning_rate": learning_rate,
            "n_steps": n_steps,
            "batch_size": batch_size,
            "train_fraction": 0.8,
            "seed": seed,
        },
    }
    return instance_dataset(scene, sites, pools, fit, pca, pipeline, timings)


def scene_classes(scene: xr.Dataset, cluster_map: dict | None):
    """Steps 1, 2 and 4: the checked scene at the instance's bands, its valid-pixel mask, and each pixel's mineral class (or -1)."""
    validate_scene(scene)
    scene = select_scene_bands(scene)
    valid = valid_pixels(scene)
    names = [str(n) for n in scene["label_name"].values]
    cluster_map = read_cluster_map() if cluster_map is None else cluster_map
    return scene, valid, cluster_labels(scene["label"].values, names, cluster_map)


def place_sites(valid, classes, n_sites: int, site_size, min_valid_fraction: float, targets, target_index, site_rule: str):
    """Step 5: the site windows by the site rule (:func:`bandits.scene.sites.choose_sites`) and the rule in words."""
    rule_text = f"greedy by class entropy, >= {min_valid_fraction:.0%} valid, stride 50"
    if site_rule == "targets" and target_index:
        rule_text = f"mission targets first ({', '.join(targets)}: the window holding most of each), then " + rule_text
    sites = choose_sites(
        valid,
        classes,
        n_sites,
        size=site_size,
        min_valid_fraction=min_valid_fraction,
        targets=target_index,
        rule=site_rule,
        class_names=MINERAL_CLASSES,
    )
    return sites, rule_text


class SitePools(NamedTuple):
    """Step 6's output: each site's valid pixels, padded to the largest site (NaN contexts, label -1, coordinates -1)."""

    contexts: np.ndarray  # (K, P, C) PCA scores
    labels: np.ndarray  # (K, P) class index
    n_pixels: np.ndarray  # (K,)
    pixel_y: np.ndarray  # (K, P)
    pixel_x: np.ndarray  # (K, P)


def site_pools(scene: xr.Dataset, sites, valid, classes, pca, n_components: int) -> SitePools:
    """Step 6: the PCA scores, classes and scene coordinates of every valid pixel of each site."""
    pools, labels, coords = [], [], []
    for site in sites:
        rows, cols = site.slices()
        cube = np.asarray(scene["reflectance"].variable[rows, cols].values, float)
        mask = valid[rows, cols]
        yy, xx = np.nonzero(mask)
        pools.append(pca.transform(cube[mask]))
        labels.append(classes[rows, cols][mask])
        coords.append((yy + site.y0, xx + site.x0))
    n_pixels = np.array([len(p) for p in pools])
    p_max = int(n_pixels.max())
    contexts = np.full((len(sites), p_max, n_components), np.nan)
    label_arr = np.full((len(sites), p_max), -1, np.int32)
    pixel_y = np.full((len(sites), p_max), -1, np.int32)
    pixel_x = np.full((len(sites), p_max), -1, np.int32)
    for k, (pool, lab, (yy, xx)) in enumerate(zip(pools, labels, coords)):
        contexts[k, : len(pool)] = pool
        label_arr[k, : len(pool)] = lab
        pixel_y[k, : len(pool)], pixel_x[k, : len(pool)] = yy, xx
    return SitePools(contexts, label_arr, n_pixels, pixel_y, pixel_x)


def instance_dataset(scene: xr.Dataset, sites, pools: SitePools, fit, pca, pipeline: dict, timings: dict) -> xr.Dataset:
    """The result: the instance Dataset (instance format) with its provenance (the scene's attributes, the pipeline, timings, versions)."""
    n_components = pools.contexts.shape[-1]
    features = [f"pc{i + 1}" for i in range(n_components)]
    provenance = {
        "scene": {k: v for k, v in scene.attrs.items()},
        "pipeline": pipeline,
        "timings_seconds": {k: round(v, 3) for k, v in timings.items()},
        "versions": {p: metadata.version(p) for p in ("aif-cmab", "jax", "optax", "xarray", "spectral")},
    }
    contexts, label_arr, n_pixels, pixel_y, pixel_x = pools
    return xr.Dataset(
        {
            "theta": (("arm", "coef", "outcome"), fit.theta, {"long_name": "best-fit softmax parameters Theta*_k"}),
            "contexts": (("arm", "pixel", "feature"), contexts, {"long_name": "PCA scores of valid site pixels"}),
            "labels": (("arm", "pixel"), label_arr, {"long_name": "class index, -1 for padding"}),
            "n_pixels": ("arm", n_pixels),
            "pixel_y": (("arm", "pixel"), pixel_y),
            "pixel_x": (("arm", "pixel"), pixel_x),
            "train_accuracy": ("arm", fit.train_accuracy),
            "test_accuracy": ("arm", fit.test_accuracy),
            "confusion": (("arm", "true_class", "predicted_class"), fit.confusion),
            "fit_loss": (("arm", "adam_step"), fit.loss),
            "explained_variance_ratio": ("component", pca.explained_variance_ratio),
            "pca_mean": ("band", pca.mean),
            "pca_components": (("feature", "band"), pca.components),
            "wavelength": ("band", scene["wavelength"].values, {"units": "nm"}),
            "site_y0": ("arm", np.array([s.y0 for s in sites])),
            "site_x0": ("arm", np.array([s.x0 for s in sites])),
            "site_height": ("arm", np.array([s.height for s in sites])),
            "site_width": ("arm", np.array([s.width for s in sites])),
        },
        coords={
            "arm": [s.name for s in sites],
            "outcome": list(MINERAL_CLASSES),
            "true_class": list(MINERAL_CLASSES),
            "predicted_class": list(MINERAL_CLASSES),
            "coef": features + ["bias"],
            "feature": features,
            "component": np.arange(1, pca.explained_variance_ratio.size + 1),
        },
        attrs={
            **format_stamp("instance"),
            "kind": "aif-cmab instance",
            "provenance": json.dumps(provenance, default=_json_default),
            "pca_n_samples": pca.n_samples,
        },
    )


def _json_default(value):
    """numpy scalars and arrays (as netCDF attributes come back) to plain JSON."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def write_instance(ds: xr.Dataset, path) -> Path:
    """Write an instance Dataset atomically (netCDF4)."""
    return write_netcdf(ds, path)


def open_instance_dataset(path) -> xr.Dataset:
    """Open an instance file into memory.

    Raises
    ------
    ValueError
        If the file is missing or not an instance file.
    """
    path = Path(path)
    ds = open_netcdf(path, "instance file", hint=_rebuild_hint(path))
    if ds.attrs.get("kind") != "aif-cmab instance":
        raise ValueError(f"{path} is not an aif-cmab instance file (build one with 'aif-cmab instance build')")
    check_format(ds.attrs, "instance", path)
    return ds


def _rebuild_hint(path: Path) -> str | None:
    """For a cached default instance: how to get a good one back."""
    if path.resolve().parent == cache_dir().resolve():
        return f"it is the cached default instance: delete {path} to rebuild it"
    return None


def instance_from_dataset(ds: xr.Dataset) -> BanditInstance:
    """The :class:`~bandits.instance.BanditInstance` an instance Dataset describes."""
    provenance = json.loads(ds.attrs.get("provenance", "{}"))
    return BanditInstance(
        theta=ds["theta"].values,
        contexts=np.nan_to_num(ds["contexts"].values),
        labels=np.maximum(ds["labels"].values, 0),
        n_pixels=ds["n_pixels"].values,
        label_names=tuple(str(v) for v in ds["outcome"].values),
        site_names=tuple(str(v) for v in ds["arm"].values),
        provenance=provenance,
    )


def open_instance(path) -> BanditInstance:
    """Read an instance file written by :func:`write_instance`."""
    return instance_from_dataset(open_instance_dataset(path))
