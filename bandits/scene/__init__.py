"""The hyperspectral scene and the offline pipeline that turns it into a bandit instance.

Scene (xarray/netCDF, :mod:`~bandits.scene.format`) -> invalid mask -> 97 bands
-> PCA to 8 components -> fine labels clustered to 14 classes -> K
non-overlapping sites -> Theta*_k by softmax regression -> instance file
(:mod:`~bandits.scene.build`). Scenes come from the synthetic Cuprite-like
generator (:mod:`~bandits.scene.synthetic`) or from real ENVI cubes
(:mod:`~bandits.scene.envi`).

``import bandits.scene`` loads nothing heavy: each name is imported from its module on first use
(:mod:`models._lazy`).
"""

from models._lazy import lazy_exports

#: Public name -> the module that defines it.
_EXPORTS = {
    "Endmembers": "bandits.scene.bands",
    "load_endmembers": "bandits.scene.bands",
    "build_instance": "bandits.scene.build",
    "instance_from_dataset": "bandits.scene.build",
    "open_instance": "bandits.scene.build",
    "open_instance_dataset": "bandits.scene.build",
    "write_instance": "bandits.scene.build",
    "default_instance": "bandits.scene.default",
    "open_envi_cube": "bandits.scene.envi",
    "read_label_map": "bandits.scene.envi",
    "scene_from_envi": "bandits.scene.envi",
    "make_scene": "bandits.scene.format",
    "open_scene": "bandits.scene.format",
    "valid_pixels": "bandits.scene.format",
    "write_scene": "bandits.scene.format",
    "cluster_labels": "bandits.scene.labels",
    "read_cluster_map": "bandits.scene.labels",
    "PCAModel": "bandits.scene.pca",
    "fit_pca": "bandits.scene.pca",
    "Site": "bandits.scene.sites",
    "check_sites": "bandits.scene.sites",
    "choose_sites": "bandits.scene.sites",
    "parse_sites": "bandits.scene.sites",
    "synthetic_scene": "bandits.scene.synthetic",
    "write_synthetic_scene": "bandits.scene.synthetic",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
