"""Candidate scoring's kept work gives the floats computed afresh: the map's FFT correlation with its spectra
kept (``correlation.MapCorrelation``) and resting heights from kept pooled grids and gathered windows."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy import signal
from scipy.spatial.transform import Rotation

from anyorder.model import Container
from anyorder.oracle.correlation import MapCorrelation
from anyorder.oracle.heightmap import Heightmap, oriented_maps

RES = 0.01


def _shapes() -> list[trimesh.Trimesh]:
    return [
        trimesh.creation.box((0.05, 0.03, 0.02)),
        trimesh.creation.cylinder(radius=0.02, height=0.06, sections=16),
        trimesh.creation.icosphere(subdivisions=2, radius=0.025),
        trimesh.creation.capsule(height=0.05, radius=0.012),
    ]


def _loop_resting_heights(hm: Heightmap, maps, pool: int) -> np.ndarray:
    """The resting heights as they were computed before: np.pad, the pooled grid, one shifted maximum per cell."""
    count_x, count_y = hm.position_counts(maps)
    if count_x == 0 or count_y == 0:
        return np.full((count_x, count_y), np.inf)
    na, nb = maps.cell_shape
    pad_x = max(count_x - 1 + na + pool - 1 - hm.heights.shape[0], 0)
    pad_y = max(count_y - 1 + nb + pool - 1 - hm.heights.shape[1], 0)
    grid = np.pad(hm.heights, ((0, pad_x), (0, pad_y)), mode="edge") if pad_x or pad_y else hm.heights
    bottom = maps.bottom
    if pool > 1:
        pooled = grid.copy()
        for d in range(pool):
            for e in range(pool):
                if d or e:
                    np.maximum(pooled[: grid.shape[0] - d, : grid.shape[1] - e], grid[d:, e:],
                               out=pooled[: grid.shape[0] - d, : grid.shape[1] - e])
        grid = pooled
        blocks_a, blocks_b = -(-na // pool), -(-nb // pool)
        padded = np.full((blocks_a * pool, blocks_b * pool), np.inf)
        padded[:na, :nb] = bottom
        block_min = padded.reshape(blocks_a, pool, blocks_b, pool).min(axis=(1, 3))
        bottom = np.full((blocks_a * pool - pool + 1, blocks_b * pool - pool + 1), np.inf)
        bottom[::pool, ::pool] = block_min
    z = np.full((count_x, count_y), -np.inf)
    for a, b in np.argwhere(np.isfinite(bottom)):
        np.maximum(z, grid[a : a + count_x, b : b + count_y] - bottom[a, b], out=z)
    np.maximum(z, 0.0, out=z)
    z[z + maps.extents[2] > hm.container.height + 1e-9] = np.inf
    return z


@pytest.mark.parametrize("pool", [1, 2, 3])
def test_resting_heights_from_kept_grids_equal_the_loop_bit_for_bit(pool):
    rng = np.random.default_rng(10 + pool)
    # a partial last cell, a container the item just fits, and a roomy one
    for container in (Container("c", 0.205, 0.153, 0.3), Container("d", 0.06, 0.05, 0.1), Container("e", 0.4, 0.3, 0.2)):
        hm = Heightmap(container, RES)
        for _ in range(2):
            hm.heights = rng.random(hm.heights.shape) * 0.08 * (rng.random(hm.heights.shape) < 0.6)
            grids: dict = {}
            for mesh in _shapes():
                for _ in range(3):
                    maps = oriented_maps(mesh, Rotation.random(random_state=rng).as_matrix(), RES)
                    expected = _loop_resting_heights(hm, maps, pool)
                    for got in (hm.resting_heights(maps, pool, grids), hm.resting_heights(maps, pool)):
                        assert got.shape == expected.shape
                        assert np.array_equal(got, expected)
            assert grids  # the pass kept its grids


def test_resting_heights_in_chunks_equal_one_gather(monkeypatch):
    import anyorder.oracle.heightmap as heightmap

    rng = np.random.default_rng(3)
    hm = Heightmap(Container("c", 0.3, 0.2, 0.3), RES)
    hm.heights = rng.random(hm.heights.shape) * 0.05
    maps = oriented_maps(_shapes()[1], Rotation.random(random_state=rng).as_matrix(), RES)
    whole = hm.resting_heights(maps)
    monkeypatch.setattr(heightmap, "_WINDOW_ELEMENTS", 7)  # a cell or two per chunk
    assert np.array_equal(hm.resting_heights(maps), whole)
    assert np.array_equal(whole, _loop_resting_heights(hm, maps, 1))


def test_map_correlation_equals_scipy_bit_for_bit():
    rng = np.random.default_rng(7)
    shapes = [(1, 1), (1, 4), (4, 1), (2, 3), (5, 5), (7, 4), (12, 9), (30, 20)]
    for map_shape in ((40, 30), (31, 17), (12, 9), (80, 60)):
        footprints = [rng.random(s) < 0.7 for s in shapes]
        sources = [rng.random(s) for s in shapes]  # a kept footprint's spectrum is named by its source's id
        for _ in range(2):  # the second map meets the footprints' spectra kept from the first
            heights = rng.random(map_shape) * 0.1 * (rng.random(map_shape) < 0.5)
            correlation = MapCorrelation(heights)
            for footprint, source in zip(footprints, sources):
                expected = signal.correlate(heights, footprint.astype(float), mode="valid") \
                    if all(m >= f for m, f in zip(map_shape, footprint.shape)) else None
                if expected is None:
                    continue
                for got in (correlation(footprint, source), correlation(footprint), correlation(footprint, source)):
                    assert got.shape == expected.shape
                    assert np.array_equal(got, expected)


def test_map_correlation_on_real_orientation_maps():
    rng = np.random.default_rng(8)
    hm = Heightmap(Container("c", 0.4, 0.3, 0.3), 0.005)
    hm.heights = rng.random(hm.heights.shape) * 0.1
    correlation = MapCorrelation(hm.heights)
    for mesh in _shapes():
        for _ in range(4):
            maps = oriented_maps(mesh, Rotation.random(random_state=rng).as_matrix(), 0.005)
            expected = signal.correlate(hm.heights, maps.footprint.astype(float), mode="valid")
            assert np.array_equal(correlation(maps.footprint, maps.bottom), expected)
