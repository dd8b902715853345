# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 05 · The hyperspectral scene and the pipeline to a bandit instance
#
# The paper's arms are 10 survey sites of 250 x 200 pixels in an AVIRIS-NG scene of Cuprite, Nevada; the
# context of a site is the PCA-reduced spectrum (8 components of 97 bands) of a random pixel in it, and the
# outcome is the geologist's mineral label clustered to 14 classes. The ground truth Theta*_k of each site is a
# softmax regression fitted to its pixels.
#
# The real cube is not reachable here, so this notebook runs the same pipeline on the **synthetic
# Cuprite-like scene**: two hydrothermal centres with concentric alteration zones, mixtures of 2-4 real USGS
# endmembers per pixel, noise, a mixture-label map and ragged invalid borders. With a real cube the only
# change is the first step (`scene_from_envi`, shown at the end on a real AVIRIS-NG crop).
#
# Set `AIF_CMAB_QUICK=1` for the reduced size used by the test suite.

# %%
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, display

from bandits.scene import (
    build_instance, instance_from_dataset, load_endmembers, open_envi_cube, synthetic_scene, valid_pixels,
)
from evaluation import scene_plots
from inference.compilation_cache import enable_compilation_cache

enable_compilation_cache()  # compiled functions are kept in ~/.cache/aif-cmab/jax and reused by later runs

QUICK = os.environ.get("AIF_CMAB_QUICK") == "1"
SHAPE = (300, 400) if QUICK else (1100, 1100)
SITE = (100, 80) if QUICK else (250, 200)
N_SITES = 3 if QUICK else 10
FIGS = Path("figures_05")
FIGS.mkdir(exist_ok=True)

# %% [markdown]
# ## Endmembers: 14 USGS spectra on 97 AVIRIS-NG bands
# USGS splib07a records (Kokaly et al. 2017), resampled with Gaussian band responses to 97 good AVIRIS-NG
# bands between 400 and 2450 nm. The gaps are the water-vapour bands the sensor flags as bad.

# %%
e = load_endmembers()
fig, ax = plt.subplots(figsize=(9, 4))
for name, s in zip(e.names, e.spectra):
    ax.plot(e.wavelength, s, ".-", markersize=2, linewidth=0.8, label=name)
ax.set_xlabel("wavelength (nm)"); ax.set_ylabel("reflectance factor"); ax.legend(ncol=2, fontsize=7)
plt.show()

# %% [markdown]
# ## The scene
# An xarray Dataset: `reflectance (y, x, band)`, `wavelength`, `label (y, x)` (fine labels, -1 where
# missing), `label_name`, `valid (y, x)` (has a spectrum). Spectra and labels are missing on different
# pixels; the pipeline drops the union.

# %%
scene = synthetic_scene(0, shape=SHAPE)
valid = valid_pixels(scene)
names = [str(n) for n in scene["label_name"].values]
used = np.unique(scene["label"].values[scene["label"].values >= 0])
print(scene)
print(f"valid pixels {valid.mean():.1%}; fine labels used {used.size}, e.g. {[names[i] for i in used[:4]]}")

# %% [markdown]
# ## From fine labels to 14 classes, and the sites
# The cluster map sends each fine label to the class of its dominant mineral. Sites are chosen greedily by
# the entropy of their class histogram among windows with at least 90 % valid pixels.

# %%
instance_ds = build_instance(scene, n_sites=N_SITES, site_size=SITE)
for path in scene_plots.scene_figures(scene, FIGS, instance_ds):
    display(Image(str(path), width=520))

# %% [markdown]
# ## PCA, ground truth and what the fit says
# The paper reports an explained variance of 0.999 at 8 components and a mean test accuracy of 76.7 %
# (62.3-93.1 %) for the per-site softmax regressions. Classes absent from a site get strongly negative
# logits: the fit learns where a mineral cannot be found.

# %%
evr = np.cumsum(instance_ds["explained_variance_ratio"].values)
acc = instance_ds["test_accuracy"].values
print(f"explained variance at 8 components: {evr[7]:.4f}")
print(f"test accuracy per site: mean {acc.mean():.1%}, min {acc.min():.1%}, max {acc.max():.1%}")
for path in scene_plots.instance_figures(instance_ds, FIGS):
    display(Image(str(path), width=620))

# %% [markdown]
# ## Run the bandit on it
# `instance_from_dataset` gives the `BanditInstance` the runner takes; `aif-cmab run --instance FILE` does the
# same from the command line.

# %%
from evaluation import final_regret_table, run_scenario

instance = instance_from_dataset(instance_ds)
ds = run_scenario("stationary", policies="aif,ts,oracle", instance=instance,
                  n_runs=2 if QUICK else 20, n_steps=8 if QUICK else 100, progress=False)
print(final_regret_table(ds).to_dataframe().round(2))

# %% [markdown]
# ## A real AVIRIS-NG cube
# The loader memory-maps ENVI cubes through SPy and reads wavelengths, the bad-band list, the reflectance
# scale factor and the no-data value from the header. Here: a real 10 x 10 x 432 crop (not Cuprite).
# `scene_from_envi(hdr, labels, out)` turns such a cube and a label map into a scene file.

# %%
crop = Path("..") / "tests" / "data" / "ang20150420t182808_corr_v1e_img_4200-4210_70-80.hdr"
cube = open_envi_cube(crop)
print(cube.data.shape, f"{cube.good.sum()} good bands of {cube.wavelength.size}")
fig, ax = plt.subplots(figsize=(9, 3.5))
spectrum = np.where(cube.good, cube.data[5, 5] / cube.scale, np.nan)
ax.plot(cube.wavelength, spectrum, linewidth=0.8, label="pixel (5, 5), bad bands blank")
ax.plot(e.wavelength, np.interp(e.wavelength, cube.wavelength, cube.data[5, 5]), "o", markersize=2, label="the 97 bands kept")
ax.set_xlabel("wavelength (nm)"); ax.set_ylabel("reflectance factor"); ax.legend(fontsize=8)
plt.show()
