"""Sites: the checks refuse bad windows; the chooser follows its stated rule (checked by brute force)."""

import numpy as np
import pytest

from bandits.scene import Site, check_sites, choose_sites, cluster_labels, parse_sites, read_cluster_map, valid_pixels


def _entropy(classes, valid, site):
    rows, cols = site.slices()
    c = classes[rows, cols][valid[rows, cols]]
    p = np.bincount(c, minlength=14) / c.size
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


@pytest.fixture(scope="module")
def maps(small_scene):
    valid = valid_pixels(small_scene)
    classes = cluster_labels(small_scene["label"].values, [str(n) for n in small_scene["label_name"].values], read_cluster_map())
    return valid, classes


def test_bad_sites_are_refused(maps):
    valid, _ = maps
    with pytest.raises(ValueError, match="overlap"):
        check_sites([Site("a", 0, 0, 50, 50), Site("b", 49, 49, 50, 50)], valid.shape)
    with pytest.raises(ValueError, match="leaves the 300 x 400 scene"):
        check_sites([Site("a", 260, 0, 50, 50)], valid.shape)
    with pytest.raises(ValueError, match="fewer than 100"):  # the left border has no spectra
        check_sites([Site("a", 100, 0, 20, 5)], valid.shape, valid)
    with pytest.raises(ValueError, match="not 'row,column'"):
        parse_sites("10;20,30")
    assert parse_sites("0,0; 0,200") == [Site("site0", 0, 0), Site("site1", 0, 200)]


def test_chooser_takes_the_most_diverse_windows_greedily(maps):
    valid, classes = maps
    size, stride = (100, 80), 50
    sites = choose_sites(valid, classes, 3, size=size, stride=stride)
    check_sites(sites, valid.shape, valid)
    # Brute force over the same candidate grid.
    candidates = [
        Site("c", y, x, *size)
        for y in range(0, valid.shape[0] - size[0] + 1, stride)
        for x in range(0, valid.shape[1] - size[1] + 1, stride)
        if valid[y : y + size[0], x : x + size[1]].mean() >= 0.9
    ]
    scores = np.array([_entropy(classes, valid, c) for c in candidates])
    best = candidates[int(np.argmax(scores))]
    assert any((s.y0, s.x0) == (best.y0, best.x0) for s in sites)
    taken = []
    for i in np.argsort(-scores, kind="stable"):
        if not any(candidates[i].overlaps(t) for t in taken):
            taken.append(candidates[i])
    assert sorted((s.y0, s.x0) for s in sites) == sorted((t.y0, t.x0) for t in taken[:3])
    with pytest.raises(ValueError, match="only .* non-overlapping"):
        choose_sites(valid, classes, 40, size=size, stride=stride)
