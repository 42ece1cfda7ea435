"""The nearest-neighbour engine agrees with brute force whichever way it computes."""

from __future__ import annotations

import numpy as np
import pytest

from swarmchoreo.core.neighbours import BRUTE_FORCE_MAX_DRONES, closest_pairs, nearest_neighbours, pairs_within


def _brute(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.linalg.norm(q[:, :, None, :] - q[:, None, :, :], axis=-1)
    n = q.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    return d.min(axis=2), d


@pytest.mark.parametrize("n", [2, 3, 17, BRUTE_FORCE_MAX_DRONES + 1, 300])
@pytest.mark.parametrize("method", ["auto", "pairs", "tree"])
def test_matches_brute_force(n: int, method: str) -> None:
    rng = np.random.default_rng(n)
    q = rng.normal(size=(5, n, 3)) * 3.0
    nearest, d = _brute(q)
    dist, pairs = closest_pairs(q, method=method)  # type: ignore[arg-type]
    np.testing.assert_allclose(dist, nearest.min(axis=1), rtol=1e-12)
    assert np.all(pairs[:, 0] < pairs[:, 1])
    np.testing.assert_allclose(d[np.arange(5), pairs[:, 0], pairs[:, 1]], dist, rtol=1e-12)
    nd, other = nearest_neighbours(q, method=method)  # type: ignore[arg-type]
    np.testing.assert_allclose(nd, nearest, rtol=1e-12)
    assert np.all(other != np.arange(n))
    np.testing.assert_allclose(np.take_along_axis(d, other[..., None], axis=2)[..., 0], nd, rtol=1e-12)
    r = float(np.median(nearest)) * 1.5
    ii, jj = np.nonzero(np.triu(d[0] <= r, 1))
    np.testing.assert_array_equal(pairs_within(q[0], r, method=method), np.stack([ii, jj], axis=1))  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["pairs", "tree"])
def test_coincident_points_are_never_their_own_neighbour(method: str) -> None:
    q = np.zeros((2, 4, 3))
    q[:, 2:] = [5.0, 0.0, 0.0]
    dist, pairs = closest_pairs(q, method=method)  # type: ignore[arg-type]
    np.testing.assert_array_equal(dist, [0.0, 0.0])
    assert np.all(pairs[:, 0] < pairs[:, 1])
    nd, other = nearest_neighbours(q, method=method)  # type: ignore[arg-type]
    np.testing.assert_array_equal(nd, 0.0)
    np.testing.assert_array_equal(other, [[1, 0, 3, 2]] * 2)


@pytest.mark.parametrize("method", ["auto", "pairs", "tree"])
def test_fewer_than_two_points(method: str) -> None:
    for n in (0, 1):
        dist, pairs = closest_pairs(np.zeros((3, n, 3)), method=method)  # type: ignore[arg-type]
        assert np.all(np.isinf(dist)) and np.all(pairs == -1)
        nd, other = nearest_neighbours(np.zeros((3, n, 3)), method=method)  # type: ignore[arg-type]
        assert nd.shape == (3, n) and other.shape == (3, n)
        assert pairs_within(np.zeros((n, 3)), 1.0, method=method).shape == (0, 2)  # type: ignore[arg-type]


def test_rejects_bad_shapes_and_methods() -> None:
    with pytest.raises(ValueError):
        closest_pairs(np.zeros((4, 3)))
    with pytest.raises(ValueError):
        nearest_neighbours(np.zeros((1, 2, 3)), method="fast")  # type: ignore[arg-type]
