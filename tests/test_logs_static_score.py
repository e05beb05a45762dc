"""The pieces of detect_static's automatic choice: the core's orientation clustering and the
built-in score's model (the misalignment fitted only where it shows)."""

from __future__ import annotations

import math

import numpy as np

import beetlecal as bc
from beetlecal import _core
from beetlecal.logs import static


def _leaders(u: np.ndarray, cos_tol: float) -> list[int]:
    """Leader clustering one vector at a time, in plain Python: the definition."""
    leaders: list[np.ndarray] = []
    labels = []
    for v in u:
        cos = [float(v @ lead) for lead in leaders]
        if cos and max(cos) >= cos_tol:
            labels.append(int(np.argmax(cos)))
        else:
            labels.append(len(leaders))
            leaders.append(v)
    return labels


def test_the_core_clusters_directions_as_the_leader_definition_does():
    rng = np.random.default_rng(3)
    cos_tol = math.cos(math.radians(static.ORIENTATION_TOLERANCE_DEG))
    for k in (1, 5, 60, 400):
        base = rng.normal(size=(12, 3))
        u = base[rng.integers(0, 12, k)] + rng.normal(scale=0.05, size=(k, 3))  # near-repeated holds
        u /= np.linalg.norm(u, axis=1)[:, None]
        labels = _core.cluster_directions(np.ascontiguousarray(u), cos_tol)
        assert labels.dtype == np.int64
        assert labels.tolist() == _leaders(u, cos_tol)
    assert _core.cluster_directions(np.zeros((0, 3)), cos_tol).shape == (0,)


def test_the_score_fits_the_misalignment_only_where_it_shows():
    """A sensor with a few mrad of misalignment: the 9-parameter score; the same log of a sensor
    without: scale and bias (3 more parameters would only cost the score degrees of freedom)."""
    with_s = bc.simulate_log(seed=2, noise=0.01)
    truth = with_s.truth
    without = bc.simulate_log(seed=2, noise=0.01, truth=bc.AccelParams(truth.scale, truth.bias))
    shows = bc.detect_static(with_s.samples, with_s.rate_hz).threshold_source
    hidden = bc.detect_static(without.samples, without.rate_hz).threshold_source
    f = [float(src.split("F = ")[1].split()[0]) for src in (shows, hidden)]
    assert "scale, bias and misalignment (it shows" in shows and f[0] > static.MISALIGNMENT_F
    assert "misalignment does not show" in hidden and f[1] < static.MISALIGNMENT_F
