"""Principal component analysis of the valid pixels, in one chunked pass.

The scatter matrix is accumulated over row blocks in float64, so a cube larger
than memory needs one block at a time and the PCA is exact over all valid
pixels (no subsample). With ``n`` valid spectra ``r_i`` (B bands) and a shift
``s`` (the first block's mean, for round-off):

    mean = s + sum_i (r_i - s) / n
    Cov  = [sum_i (r_i - s)(r_i - s)^T - n (mean - s)(mean - s)^T] / (n - 1)
    Cov  = U diag(lambda) U^T,   lambda_1 >= ... >= lambda_B

The scores are ``x = U_C^T (r - mean)`` (sklearn's convention, with each
component's sign fixed so that its largest-magnitude loading is positive).
The explained-variance ratio of component j is ``lambda_j / sum(lambda)``.
"""

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np


class PCAModel(NamedTuple):
    """A fitted PCA.

    Attributes
    ----------
    mean : ndarray, (B,)
    components : ndarray, (C, B)
        Rows are the principal axes ``U_C^T``.
    explained_variance : ndarray, (B,)
        All eigenvalues, largest first (the full curve, not only C).
    explained_variance_ratio : ndarray, (B,)
    n_samples : int
    """

    mean: np.ndarray
    components: np.ndarray
    explained_variance: np.ndarray
    explained_variance_ratio: np.ndarray
    n_samples: int

    @property
    def n_components(self) -> int:
        """The number of components kept."""
        return int(self.components.shape[0])

    def transform(self, spectra) -> np.ndarray:
        """Scores ``(..., C)`` of spectra ``(..., B)``."""
        return (np.asarray(spectra, float) - self.mean) @ self.components.T


def fit_pca(blocks: Iterable[np.ndarray], n_components: int = 8) -> PCAModel:
    """Fit a PCA from an iterable of ``(n_i, B)`` blocks of valid spectra.

    Raises
    ------
    ValueError
        If fewer than two spectra or fewer bands than components are given,
        or a block holds a non-finite value.
    """
    shift = scatter = total = None
    n = 0
    for block in blocks:
        block = np.asarray(block, np.float64)
        if block.size == 0:
            continue
        if not np.all(np.isfinite(block)):
            raise ValueError("PCA input holds NaN or inf; pass valid pixels only")
        if shift is None:
            shift = block.mean(axis=0)
            scatter = np.zeros((block.shape[1], block.shape[1]))
            total = np.zeros(block.shape[1])
        centred = block - shift
        scatter += centred.T @ centred
        total += centred.sum(axis=0)
        n += block.shape[0]
    if n < 2:
        raise ValueError(f"PCA needs at least two valid spectra, got {n}")
    n_bands = scatter.shape[0]
    if not 1 <= n_components <= n_bands:
        raise ValueError(f"n_components must be in 1..{n_bands}, got {n_components}")
    delta = total / n
    cov = (scatter - n * np.outer(delta, delta)) / (n - 1)
    eigval, eigvec = np.linalg.eigh(cov)
    eigval, eigvec = np.clip(eigval[::-1], 0.0, None), eigvec[:, ::-1]
    components = eigvec[:, :n_components].T
    signs = np.sign(components[np.arange(n_components), np.argmax(np.abs(components), axis=1)])
    components = components * signs[:, None]
    return PCAModel(shift + delta, components, eigval, eigval / eigval.sum(), n)


def scene_blocks(reflectance, valid, block_rows: int = 128, progress: bool = False):
    """Yield the valid spectra of a (lazy) ``(y, x, band)`` cube, ``block_rows`` rows at a time."""
    from tqdm.auto import tqdm

    height = reflectance.shape[0]
    for y0 in tqdm(range(0, height, block_rows), desc="PCA rows", unit="block", disable=not progress):
        y1 = min(y0 + block_rows, height)
        cube = np.asarray(reflectance[y0:y1])
        yield cube[np.asarray(valid[y0:y1], bool)]
