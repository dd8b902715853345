"""Bandit instances: the true parameters and the context pools of K arms (sites).

An instance holds, per arm ``k``: the true ``Theta*_k`` of shape ``(C + 1, F)``,
a pool of contexts (one per pixel of the site, ``(n_pixels, C)``) and the
pixels' labels. The agent never sees ``Theta*``; it is used for the
pseudo-regret ``psi_{k,t} = p(f_p | Theta*_k, x_{k,t})`` and, in ``model`` mode,
to draw outcomes.

:func:`synthetic_instance` makes a seeded instance with the paper's sizes
(K = 10, C = 8, F = 14): site-specific Gaussian context pools, strongly
negative biases (about -20) for labels absent at a site, labels drawn from the
softmax. The hyperspectral scene pipeline builds instances from real spectra.
"""

from dataclasses import dataclass, field

import numpy as np

#: The 14 mineral classes of the paper's label clustering.
MINERAL_CLASSES = (
    "alunite",
    "kaolinite",
    "dickite",
    "halloysite",
    "pyrophyllite",
    "mica",
    "smectite",
    "nontronite",
    "buddingtonite",
    "calcite",
    "silica",
    "jarosite",
    "hematite",
    "goethite",
)


@dataclass(frozen=True, eq=False)
class BanditInstance:
    """True parameters, context pools and labels of K arms.

    Attributes
    ----------
    theta : ndarray, (K, C + 1, F)
    contexts : ndarray, (K, P, C)
        Context pools; rows ``>= n_pixels[k]`` of arm k are padding.
    labels : ndarray of int, (K, P)
    n_pixels : ndarray of int, (K,)
        Valid pixels per arm; contexts are drawn uniformly among them.
    label_names : tuple of str, (F,)
    site_names : tuple of str, (K,)
    provenance : dict
        JSON-safe description of where the instance came from.
    """

    theta: np.ndarray
    contexts: np.ndarray
    labels: np.ndarray
    n_pixels: np.ndarray
    label_names: tuple
    site_names: tuple
    provenance: dict = field(default_factory=dict)

    def __post_init__(self):
        k, c1, f = np.shape(self.theta)
        if np.shape(self.contexts)[0] != k or np.shape(self.contexts)[2] != c1 - 1:
            raise ValueError(f"contexts must be (K={k}, P, C={c1 - 1}), got {np.shape(self.contexts)}")
        if np.shape(self.labels) != np.shape(self.contexts)[:2]:
            raise ValueError(f"labels must be (K, P) = {np.shape(self.contexts)[:2]}, got {np.shape(self.labels)}")
        if len(self.label_names) != f or len(self.site_names) != k:
            raise ValueError("label_names must have F entries and site_names K entries")
        if np.any(np.asarray(self.n_pixels) < 1) or np.any(np.asarray(self.n_pixels) > np.shape(self.contexts)[1]):
            raise ValueError("n_pixels must be in 1..P for every arm")

    @property
    def n_arms(self) -> int:
        """K, the number of sites."""
        return int(np.shape(self.theta)[0])

    @property
    def n_features(self) -> int:
        """C, the context length."""
        return int(np.shape(self.theta)[1]) - 1

    @property
    def n_outcomes(self) -> int:
        """F, the number of labels."""
        return int(np.shape(self.theta)[2])

    def site_psi(self) -> np.ndarray:
        """``(K, F)``: each site's mean probability of each label over its pixels, ``mean_p softmax(Theta*_k^T x~_p)``.

        The ``psi_k`` of the paper's eq. 2 for a target ``f`` is ``site_psi()[k, f]``: the chance that a
        pixel drawn uniformly from site ``k`` shows ``f`` under the best fit.
        """
        theta = np.asarray(self.theta, float)
        x = np.asarray(self.contexts, float)
        z = np.einsum("kpc,kcf->kpf", x, theta[:, :-1]) + theta[:, None, -1]
        z -= z.max(axis=-1, keepdims=True)
        probs = np.exp(z)
        probs /= probs.sum(axis=-1, keepdims=True)
        valid = np.arange(x.shape[1])[None, :] < np.asarray(self.n_pixels)[:, None]
        return np.einsum("kpf,kp->kf", probs, valid) / np.asarray(self.n_pixels)[:, None]

    def label_index(self, name: str) -> int:
        """Index of the outcome label called ``name``.

        Raises
        ------
        ValueError
            If the instance has no such label; the message lists the labels.
        """
        try:
            return self.label_names.index(name)
        except ValueError:
            raise ValueError(f"no outcome label {name!r}; labels are {', '.join(self.label_names)}") from None


def synthetic_instance(
    seed: int = 0,
    *,
    n_arms: int = 10,
    n_features: int = 8,
    n_outcomes: int = 14,
    n_pixels: int = 2000,
    present: tuple[int, int] = (3, 7),
    absent_bias: float = -20.0,
    weight_scale: float = 1.0,
    bias_scale: float = 1.5,
) -> BanditInstance:
    """A seeded synthetic instance with the paper's structure.

    Site ``k`` has a context pool ``x = mu_k + s * eps`` whose per-feature scale
    ``s_c = 0.6 ** c`` decays like PCA scores. Between ``present[0]`` and
    ``present[1]`` labels are present at each site (bias ``~ N(0, bias_scale^2)``);
    the others get ``absent_bias + N(0, 1)``. Weights are ``N(0, weight_scale^2)``.
    Every label is present at two sites at least. Labels are drawn from
    ``softmax(Theta*_k^T [x, 1])``.
    """
    if n_arms < 2 or n_outcomes < 2 or n_features < 1 or n_pixels < 1:
        raise ValueError("need K >= 2 arms, F >= 2 outcomes, C >= 1 features and at least one pixel")
    rng = np.random.default_rng(seed)
    lo, hi = min(present[0], n_outcomes), min(present[1], n_outcomes)
    present_mask = np.zeros((n_arms, n_outcomes), dtype=bool)
    for k in range(n_arms):
        present_mask[k, rng.choice(n_outcomes, size=rng.integers(lo, hi + 1), replace=False)] = True
    for f in range(n_outcomes):  # every label at two sites at least
        while present_mask[:, f].sum() < min(2, n_arms):
            present_mask[rng.integers(n_arms), f] = True
    weights = weight_scale * rng.standard_normal((n_arms, n_features, n_outcomes))
    bias = np.where(
        present_mask,
        bias_scale * rng.standard_normal((n_arms, n_outcomes)),
        absent_bias + rng.standard_normal((n_arms, n_outcomes)),
    )
    theta = np.concatenate([weights, bias[:, None, :]], axis=1)
    site_mean = rng.standard_normal((n_arms, 1, n_features))
    scale = 0.6 ** np.arange(n_features)
    contexts = site_mean + scale * rng.standard_normal((n_arms, n_pixels, n_features))
    z = np.einsum("kpc,kcf->kpf", contexts, weights) + bias[:, None, :]
    probs = np.exp(z - z.max(-1, keepdims=True))
    probs /= probs.sum(-1, keepdims=True)
    u = rng.random((n_arms, n_pixels, 1))
    labels = np.minimum((probs.cumsum(-1) < u).sum(-1), n_outcomes - 1)
    names = MINERAL_CLASSES if n_outcomes == len(MINERAL_CLASSES) else tuple(f"label{f}" for f in range(n_outcomes))
    return BanditInstance(
        theta=theta,
        contexts=contexts,
        labels=labels.astype(np.int32),
        n_pixels=np.full(n_arms, n_pixels, dtype=np.int32),
        label_names=tuple(names),
        site_names=tuple(f"site{k}" for k in range(n_arms)),
        provenance={
            "generator": "bandits.instance.synthetic_instance",
            "seed": int(seed),
            "n_pixels": int(n_pixels),
            "present": list(present),
            "absent_bias": float(absent_bias),
            "weight_scale": float(weight_scale),
            "bias_scale": float(bias_scale),
        },
    )
