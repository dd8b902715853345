"""Search sites: non-overlapping rectangular windows of the scene (250 x 200 pixels in the paper).

Rule of :func:`choose_sites` (when no coordinates are given)
    Candidate windows lie on a grid of stride ``stride`` pixels. A candidate
    qualifies when at least ``min_valid_fraction`` of its pixels are valid
    (spectrum and label). Its score is the Shannon entropy (nats) of its class
    histogram, the label diversity. Windows are taken greedily, highest score
    first, skipping any that overlaps one already taken; ties go to the
    smaller ``(y0, x0)``.
"""

from typing import NamedTuple

import numpy as np

SITE_SHAPE = (250, 200)


class Site(NamedTuple):
    """A window ``rows y0:y0+height, columns x0:x0+width``."""

    name: str
    y0: int
    x0: int
    height: int = SITE_SHAPE[0]
    width: int = SITE_SHAPE[1]

    def slices(self) -> tuple[slice, slice]:
        return slice(self.y0, self.y0 + self.height), slice(self.x0, self.x0 + self.width)

    def overlaps(self, other: "Site") -> bool:
        return not (
            self.y0 + self.height <= other.y0
            or other.y0 + other.height <= self.y0
            or self.x0 + self.width <= other.x0
            or other.x0 + other.width <= self.x0
        )


def check_sites(sites, shape: tuple[int, int], valid=None, *, min_valid: int = 100) -> None:
    """Check that sites lie inside the scene, do not overlap and have enough valid pixels.

    Raises
    ------
    ValueError
        Naming the first offending site.
    """
    height, width = shape
    if len(sites) == 0:
        raise ValueError("no site given")
    for i, site in enumerate(sites):
        if site.height <= 0 or site.width <= 0:
            raise ValueError(f"site {site.name} has a non-positive size {site.height} x {site.width}")
        if site.y0 < 0 or site.x0 < 0 or site.y0 + site.height > height or site.x0 + site.width > width:
            raise ValueError(
                f"site {site.name} (rows {site.y0}:{site.y0 + site.height}, columns {site.x0}:{site.x0 + site.width}) "
                f"leaves the {height} x {width} scene"
            )
        for other in sites[:i]:
            if site.overlaps(other):
                raise ValueError(f"sites {other.name} and {site.name} overlap")
        if valid is not None:
            n_valid = int(np.asarray(valid[site.slices()]).sum())
            if n_valid < min_valid:
                raise ValueError(f"site {site.name} has {n_valid} valid pixels, fewer than {min_valid}")


def parse_sites(text: str, size: tuple[int, int] = SITE_SHAPE) -> list[Site]:
    """Sites from ``"y0,x0;y0,x0;..."`` (top-left corners), each of ``size``."""
    sites = []
    for i, item in enumerate(t for t in text.split(";") if t.strip()):
        try:
            y0, x0 = (int(v) for v in item.split(","))
        except ValueError:
            raise ValueError(f"site {item!r} is not 'row,column'") from None
        sites.append(Site(f"site{i}", y0, x0, *size))
    return sites


def choose_sites(
    valid,
    classes,
    n_sites: int,
    *,
    size: tuple[int, int] = SITE_SHAPE,
    stride: int = 50,
    min_valid_fraction: float = 0.9,
    n_classes: int = 14,
) -> list[Site]:
    """Choose ``n_sites`` non-overlapping windows by the rule in the module docstring.

    Raises
    ------
    ValueError
        If fewer than ``n_sites`` windows qualify.
    """
    valid = np.asarray(valid, bool)
    classes = np.asarray(classes)
    height, width = valid.shape
    h, w = size
    if h > height or w > width:
        raise ValueError(f"a {h} x {w} site does not fit in the {height} x {width} scene")
    # Class histograms of all windows from 2-D prefix sums, one per class.
    onehot = np.zeros((n_classes + 1, height + 1, width + 1), np.int64)
    for c in range(n_classes):
        onehot[c, 1:, 1:] = np.cumsum(np.cumsum(valid & (classes == c), 0), 1)
    onehot[n_classes, 1:, 1:] = np.cumsum(np.cumsum(valid, 0), 1)
    ys = np.arange(0, height - h + 1, stride)
    xs = np.arange(0, width - w + 1, stride)
    Y, X = np.meshgrid(ys, xs, indexing="ij")
    Y, X = Y.ravel(), X.ravel()
    counts = onehot[:, Y + h, X + w] - onehot[:, Y, X + w] - onehot[:, Y + h, X] + onehot[:, Y, X]
    n_valid = counts[n_classes]
    p = counts[:n_classes] / np.maximum(n_valid, 1)
    entropy = -np.sum(np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0), axis=0)
    ok = n_valid >= min_valid_fraction * h * w
    order = [i for i in np.lexsort((X, Y, -entropy)) if ok[i]]
    chosen: list[Site] = []
    for i in order:
        site = Site(f"site{len(chosen)}", int(Y[i]), int(X[i]), h, w)
        if not any(site.overlaps(other) for other in chosen):
            chosen.append(site)
            if len(chosen) == n_sites:
                break
    if len(chosen) < n_sites:
        raise ValueError(
            f"only {len(chosen)} non-overlapping {h} x {w} sites with >= {min_valid_fraction:.0%} valid pixels "
            f"fit in the scene; {n_sites} were asked for"
        )
    # Name sites in reading order (top to bottom, left to right).
    chosen.sort(key=lambda s: (s.y0, s.x0))
    return [s._replace(name=f"site{i}") for i, s in enumerate(chosen)]
