"""Search sites: non-overlapping rectangular windows of the scene (250 x 200 pixels in the paper).

Rules of :func:`choose_sites` (when no coordinates are given)
    Candidate windows lie on a grid of stride ``stride`` pixels. A candidate
    qualifies when at least ``min_valid_fraction`` of its pixels are valid
    (spectrum and label).

    ``"targets"`` (mission targets first, the default): what a planner who
    chooses sites from a prior mineral map does. For each target class in
    the order given, reserve the qualifying window that does not overlap one
    already reserved and holds the most pixels of that class (ties: the
    larger share of the class, then the smaller ``(y0, x0)``). The remaining
    sites follow the entropy rule.

    ``"entropy"``: the score is the Shannon entropy (nats) of the window's
    class histogram, the label diversity. Windows are taken greedily, highest
    score first, skipping any that overlaps one already taken; ties go to the
    smaller ``(y0, x0)``.
"""

from typing import NamedTuple

import numpy as np

SITE_SHAPE = (250, 200)
#: The site rules of :func:`choose_sites` (module docstring).
SITE_RULES = ("targets", "entropy")


class Site(NamedTuple):
    """A window ``rows y0:y0+height, columns x0:x0+width``."""

    name: str
    y0: int
    x0: int
    height: int = SITE_SHAPE[0]
    width: int = SITE_SHAPE[1]

    def slices(self) -> tuple[slice, slice]:
        """``(rows, cols)`` slices of the window in the scene."""
        return slice(self.y0, self.y0 + self.height), slice(self.x0, self.x0 + self.width)

    def overlaps(self, other: "Site") -> bool:
        """Whether this window and ``other`` share a pixel."""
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


def target_classes(names, class_names) -> list[int]:
    """Indices of the target ``names`` among ``class_names``.

    Raises
    ------
    ValueError
        For a name that is not a class; the message lists the classes.
    """
    class_names = [str(c) for c in class_names]
    out = []
    for target in names:
        if str(target) not in class_names:
            raise ValueError(f"target {target!r} is not a label of the scene; labels are {', '.join(class_names)}")
        out.append(class_names.index(str(target)))
    return out


def _window_counts(valid, classes, n_classes, size, stride):
    """Corners ``(Y, X)`` of the candidate windows and their class counts ``(n_classes + 1, n)`` (last: valid pixels)."""
    height, width = valid.shape
    h, w = size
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
    return Y, X, counts


def choose_sites(
    valid,
    classes,
    n_sites: int,
    *,
    size: tuple[int, int] = SITE_SHAPE,
    stride: int = 50,
    min_valid_fraction: float = 0.9,
    n_classes: int = 14,
    targets=(),
    rule: str = "targets",
    class_names=None,
) -> list[Site]:
    """Choose ``n_sites`` non-overlapping windows by ``rule`` (module docstring).

    Parameters
    ----------
    valid, classes : (H, W) arrays: valid pixels and their class index.
    n_sites : int
    targets : sequence of int
        Mission target classes, in order (used by the ``"targets"`` rule; with
        none it is the entropy rule).
    rule : {"targets", "entropy"}
    class_names : sequence of str, optional
        Names of the classes, for messages.

    Raises
    ------
    ValueError
        For an unknown rule, more targets than sites, a repeated target, a
        target no qualifying window holds, or fewer than ``n_sites`` windows
        that qualify.
    """
    if rule not in SITE_RULES:
        raise ValueError(f"unknown site rule {rule!r}; choose one of {', '.join(SITE_RULES)}")
    targets = [int(t) for t in targets] if rule == "targets" else []
    name = (lambda c: str(class_names[c])) if class_names is not None else (lambda c: f"class {c}")  # noqa: E731
    if len(targets) > n_sites:
        raise ValueError(
            f"{len(targets)} targets ({', '.join(name(t) for t in targets)}) for {n_sites} sites: each target needs a site of its own"
        )
    if len(set(targets)) != len(targets):
        raise ValueError(f"a target is listed twice in {', '.join(name(t) for t in targets)}")
    for t in targets:
        if not 0 <= t < n_classes:
            raise ValueError(f"target class {t} is not in 0..{n_classes - 1}")
    valid = np.asarray(valid, bool)
    classes = np.asarray(classes)
    height, width = valid.shape
    h, w = size
    if h > height or w > width:
        raise ValueError(f"a {h} x {w} site does not fit in the {height} x {width} scene")
    Y, X, counts = _window_counts(valid, classes, n_classes, size, stride)
    n_valid = counts[n_classes]
    ok = n_valid >= min_valid_fraction * h * w
    chosen: list[Site] = []

    def free(i):
        site = Site("", int(Y[i]), int(X[i]), h, w)
        return not any(site.overlaps(other) for other in chosen)

    for t in targets:
        held = counts[t]
        share = held / np.maximum(n_valid, 1)
        order = [i for i in np.lexsort((X, Y, -share, -held)) if ok[i] and held[i] > 0 and free(i)]
        if not order:
            if not np.any(held[ok] > 0):
                raise ValueError(f"target {name(t)}: the map holds it in no {h} x {w} window with >= {min_valid_fraction:.0%} valid pixels")
            raise ValueError(f"target {name(t)}: every window that holds it overlaps an earlier target's site")
        i = order[0]
        chosen.append(Site(f"target {name(t)}", int(Y[i]), int(X[i]), h, w))
    p = counts[:n_classes] / np.maximum(n_valid, 1)
    entropy = -np.sum(np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0), axis=0)
    for i in np.lexsort((X, Y, -entropy)):
        if len(chosen) == n_sites:
            break
        if ok[i] and free(i):
            chosen.append(Site("", int(Y[i]), int(X[i]), h, w))
    if len(chosen) < n_sites:
        raise ValueError(
            f"only {len(chosen)} non-overlapping {h} x {w} sites with >= {min_valid_fraction:.0%} valid pixels "
            f"fit in the scene; {n_sites} were asked for"
        )
    # Name sites in reading order (top to bottom, left to right).
    chosen.sort(key=lambda s: (s.y0, s.x0))
    return [s._replace(name=f"site{i}") for i, s in enumerate(chosen)]
