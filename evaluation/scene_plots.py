"""Figures of the scene and of the instance built from it (PNG, matplotlib).

Scene: a false-colour composite with the sites outlined, the class map, the
mean spectrum of each class beside its USGS endmember. Instance: the PCA's
cumulative explained variance, per-site confusion matrices, per-site
histograms of the learned biases.
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from bandits.files import save_figure
from bandits.instance import MINERAL_CLASSES

#: SWIR false colour for alteration minerals: R 2160 nm, G 2200 nm, B 2340 nm
#: (alunite/kaolinite/calcite absorptions), the usual Cuprite choice being SWIR.
FALSE_COLOUR_NM = (2160.0, 2200.0, 2340.0)


def _stretch(band, valid):
    lo, hi = np.nanpercentile(band[valid], [2, 98]) if valid.any() else (0.0, 1.0)
    return np.clip((band - lo) / max(hi - lo, 1e-12), 0, 1)


def _class_colours():
    return plt.get_cmap("tab20")(np.arange(len(MINERAL_CLASSES)))


def _outline_sites(ax, sites):
    from matplotlib.patches import Rectangle

    for name, y0, x0, h, w in sites:
        ax.add_patch(Rectangle((x0 - 0.5, y0 - 0.5), w, h, fill=False, edgecolor="white", linewidth=1.5))
        ax.text(x0 + 4, y0 + 14, name, color="white", fontsize=7)


def site_windows(instance_ds):
    """``(name, y0, x0, height, width)`` of each site of an instance Dataset."""
    return [
        (str(n), int(y), int(x), int(h), int(w))
        for n, y, x, h, w in zip(
            instance_ds["arm"].values,
            instance_ds["site_y0"].values,
            instance_ds["site_x0"].values,
            instance_ds["site_height"].values,
            instance_ds["site_width"].values,
        )
    ]


def plot_false_colour(scene, path, sites=(), max_pixels: int = 800):
    """False-colour composite (:data:`FALSE_COLOUR_NM`) with sites outlined; strided to ``max_pixels`` a side."""
    height, width = scene.sizes["y"], scene.sizes["x"]
    step = max(1, int(np.ceil(max(height, width) / max_pixels)))
    bands = [int(np.argmin(np.abs(scene["wavelength"].values - nm))) for nm in FALSE_COLOUR_NM]
    cube = np.asarray(scene["reflectance"].variable[::step, ::step, bands].values, float)
    valid = np.isfinite(cube).all(-1)
    rgb = np.stack([_stretch(cube[..., i], valid) for i in range(3)], -1)
    rgb[~valid] = 0.1
    fig, ax = plt.subplots(figsize=(7, 7 * height / width))
    ax.imshow(rgb, extent=(-0.5, width - 0.5, height - 0.5, -0.5), interpolation="nearest")
    _outline_sites(ax, sites)
    wl = scene["wavelength"].values[bands]
    ax.set_title(f"false colour R {wl[0]:.0f} / G {wl[1]:.0f} / B {wl[2]:.0f} nm, {len(sites)} sites")
    ax.set_xlabel("x (pixel)")
    ax.set_ylabel("y (pixel)")
    return _save(fig, path)


def plot_class_map(classes, path, sites=(), max_pixels: int = 800):
    """The 14-class map (-1, no data, in black) with sites outlined."""
    from matplotlib.colors import ListedColormap

    height, width = classes.shape
    step = max(1, int(np.ceil(max(height, width) / max_pixels)))
    shown = classes[::step, ::step]
    colours = np.vstack([[0, 0, 0, 1], _class_colours()])
    fig, ax = plt.subplots(figsize=(8.5, 7 * height / width))
    im = ax.imshow(
        shown + 1,
        cmap=ListedColormap(colours),
        vmin=-0.5,
        vmax=len(MINERAL_CLASSES) + 0.5,
        extent=(-0.5, width - 0.5, height - 0.5, -0.5),
        interpolation="nearest",
    )
    _outline_sites(ax, sites)
    bar = fig.colorbar(im, ax=ax, ticks=np.arange(len(MINERAL_CLASSES) + 1), fraction=0.04)
    bar.ax.set_yticklabels(["no data", *MINERAL_CLASSES], fontsize=7)
    ax.set_title("mineral classes (fine labels clustered to 14)")
    return _save(fig, path)


def plot_class_spectra(scene, classes, path, endmembers=None, n_rows: int = 64, seed: int = 0):
    """Median and 10-90 % band of each class's spectra (valid pixels of ``n_rows`` random rows), with its endmember."""
    rng = np.random.default_rng(seed)
    height = classes.shape[0]
    rows = np.sort(rng.choice(height, size=min(n_rows, height), replace=False))
    cube = np.asarray(scene["reflectance"].variable[rows].values)
    valid = (classes[rows] >= 0) & np.isfinite(cube).all(-1)
    spectra, cls = cube[valid], classes[rows][valid]
    wl = scene["wavelength"].values
    fig, axes = plt.subplots(4, 4, figsize=(13, 10), sharex=True)
    for c, ax in enumerate(axes.ravel()):
        if c >= len(MINERAL_CLASSES):
            ax.axis("off")
            continue
        rows = spectra[cls == c]
        if len(rows):
            lo, mid, hi = np.percentile(rows, [10, 50, 90], axis=0)
            ax.fill_between(wl, lo, hi, color=_class_colours()[c], alpha=0.4, linewidth=0)
            ax.plot(wl, mid, color=_class_colours()[c], label=f"scene median (n={len(rows)})")
        if endmembers is not None:
            ax.plot(endmembers.wavelength, endmembers.spectra[c], "k--", linewidth=0.8, label="USGS endmember")
        ax.set_title(MINERAL_CLASSES[c], fontsize=9)
        ax.set_ylim(0, None)
        if c == 0:
            ax.legend(fontsize=6)
    fig.supxlabel("wavelength (nm)")
    fig.supylabel("reflectance factor")
    return _save(fig, path)


def plot_explained_variance(instance_ds, path, n_show: int = 20):
    """Cumulative explained-variance ratio against the number of components (paper Fig. 6)."""
    evr = np.cumsum(instance_ds["explained_variance_ratio"].values)[:n_show]
    n = instance_ds.sizes["feature"]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(np.arange(1, evr.size + 1), evr, "o-", markersize=3)
    ax.axvline(n, color="grey", linestyle=":")
    ax.annotate(f"{evr[n - 1]:.4f} at {n}", (n, evr[n - 1]), textcoords="offset points", xytext=(8, -14))
    ax.set_xlabel("number of components")
    ax.set_ylabel("cumulative explained variance ratio")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _site_grid(n):
    cols = min(5, n)
    rows = int(np.ceil(n / cols))
    return rows, cols


def plot_confusion_matrices(instance_ds, path):
    """Row-normalised test-set confusion matrix of Theta*_k per site (paper Fig. 8)."""
    conf = instance_ds["confusion"].values
    rows, cols = _site_grid(conf.shape[0])
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    for k, ax in enumerate(axes.ravel()):
        if k >= conf.shape[0]:
            ax.axis("off")
            continue
        total = conf[k].sum(1, keepdims=True)
        ax.imshow(np.where(total > 0, conf[k] / np.maximum(total, 1), np.nan), vmin=0, vmax=1, cmap="viridis")
        acc = float(instance_ds["test_accuracy"].values[k])
        ax.set_title(f"{instance_ds['arm'].values[k]}: accuracy {acc:.1%}", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.supxlabel("predicted class (0-13)")
    fig.supylabel("true class (0-13)")
    return _save(fig, path)


def plot_bias_histograms(instance_ds, path):
    """Histogram of the 14 learned biases per site (paper Fig. 9), classes absent from the site in orange."""
    bias = instance_ds["theta"].values[:, -1, :]
    labels, n_pixels = instance_ds["labels"].values, instance_ds["n_pixels"].values
    rows, cols = _site_grid(bias.shape[0])
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 2.4 * rows), squeeze=False, sharex=True)
    edges = np.linspace(min(bias.min(), -1.0), max(bias.max(), 1.0), 25)
    for k, ax in enumerate(axes.ravel()):
        if k >= bias.shape[0]:
            ax.axis("off")
            continue
        present = np.bincount(labels[k, : n_pixels[k]], minlength=bias.shape[1]) > 0
        ax.hist(
            [bias[k][present], bias[k][~present]], bins=edges, stacked=True, color=["tab:blue", "tab:orange"], label=["present", "absent"]
        )
        ax.set_title(str(instance_ds["arm"].values[k]), fontsize=8)
        if k == 0:
            ax.legend(fontsize=7)
    fig.supxlabel("learned bias")
    return _save(fig, path)


def _save(fig, path):
    fig.tight_layout()
    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)


def scene_figures(scene, out_dir, instance_ds=None, cluster_map=None) -> list[Path]:
    """Write false_colour.png, class_map.png, class_spectra.png for a scene (sites from ``instance_ds``)."""
    from bandits.scene.bands import load_endmembers
    from bandits.scene.labels import cluster_labels, read_cluster_map

    out_dir = Path(out_dir)
    sites = site_windows(instance_ds) if instance_ds is not None else ()
    classes = cluster_labels(
        scene["label"].values,
        [str(n) for n in scene["label_name"].values],
        read_cluster_map() if cluster_map is None else cluster_map,
    )
    return [
        plot_false_colour(scene, out_dir / "false_colour.png", sites),
        plot_class_map(classes, out_dir / "class_map.png", sites),
        plot_class_spectra(scene, classes, out_dir / "class_spectra.png", load_endmembers()),
    ]


def instance_figures(instance_ds, out_dir) -> list[Path]:
    """Write explained_variance.png, confusion_matrices.png, bias_histograms.png for an instance."""
    out_dir = Path(out_dir)
    return [
        plot_explained_variance(instance_ds, out_dir / "explained_variance.png"),
        plot_confusion_matrices(instance_ds, out_dir / "confusion_matrices.png"),
        plot_bias_histograms(instance_ds, out_dir / "bias_histograms.png"),
    ]
