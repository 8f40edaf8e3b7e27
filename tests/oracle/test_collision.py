"""Collision scenes: names, touching allowed, penetration depth, walls, containment."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from anyorder.errors import InputError
from anyorder.model import Container
from anyorder.oracle.bodies import PlacedBody
from anyorder.oracle.collision import (
    WALL_NAMES,
    CollisionScene,
    contained,
    container_walls,
    penetration_depth,
)

BOX = Container("box", 0.4, 0.3, 0.2)


def cube(lo, size=0.1):
    lo = np.asarray(lo, dtype=float)
    return trimesh.creation.box(bounds=[lo, lo + size])


def body(name, lo, size=0.1):
    mesh = cube(lo, size)
    return PlacedBody(name, mesh, 1.0, mesh.center_mass)


def test_boxes_apart_do_not_collide():
    scene = CollisionScene()
    scene.add(body("a", [0, 0, 0]))
    probe = cube([0.12, 0, 0])
    assert scene.penetrations(probe) == []
    name, gap = scene.min_distance(probe)
    assert name == "a" and gap == pytest.approx(0.02)


def test_touching_faces_are_allowed():
    scene = CollisionScene()
    scene.add(body("a", [0, 0, 0]))
    for lo in ([0.1, 0, 0], [0, 0, 0.1], [0.1, 0.1, 0.1], [0.05, 0.1, 0.02]):
        assert scene.penetrations(cube(lo)) == []
        assert scene.min_distance(cube(lo))[1] == pytest.approx(0.0, abs=1e-9)


def test_touching_within_tolerance_is_allowed_beyond_is_not():
    scene = CollisionScene()
    scene.add(body("a", [0, 0, 0]))
    assert scene.penetrations(cube([0.0997, 0, 0]), tolerance=0.0005) == []
    hits = scene.penetrations(cube([0.099, 0, 0]), tolerance=0.0005)
    assert [n for n, _ in hits] == ["a"] and hits[0][1] == pytest.approx(0.001, abs=1e-6)


def test_one_centimetre_overlap_reports_name_and_depth():
    scene = CollisionScene()
    scene.add(body("a", [0, 0, 0]))
    scene.add(body("b", [0.3, 0, 0]))
    scene.add(body("c", [0, 0.2, 0]))
    hits = scene.penetrations(cube([0.09, 0, 0]))
    assert [n for n, _ in hits] == ["a"]
    assert hits[0][1] == pytest.approx(0.01, abs=1e-6)
    hits = scene.penetrations(cube([0.0, 0.11, 0.0]))  # overlaps c by 1 cm in y only
    assert [n for n, _ in hits] == ["c"]
    assert hits[0][1] == pytest.approx(0.01, abs=1e-6)
    name, signed = scene.min_distance(cube([0.09, 0, 0]))
    assert name == "a" and signed == pytest.approx(-0.01, abs=1e-6)


def test_nested_bodies_penetrate_without_crossing_surfaces():
    scene = CollisionScene()
    scene.add(body("big", [0, 0, 0], size=0.2))
    hits = scene.penetrations(cube([0.08, 0.08, 0.08], size=0.04))
    assert [n for n, _ in hits] == ["big"] and hits[0][1] == pytest.approx(0.08, abs=1e-6)
    scene2 = CollisionScene()
    scene2.add(cube([0.08, 0.08, 0.08], size=0.04), "small")
    assert [n for n, _ in scene2.penetrations(cube([0, 0, 0], size=0.2))] == ["small"]


def test_rotated_item_penetration():
    scene = CollisionScene()
    scene.add(body("a", [0, 0, 0]))
    probe = trimesh.creation.box((0.1, 0.1, 0.1))
    probe.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 4, [0, 0, 1]))
    # a diamond whose corner pokes 5 mm into the cube's +x face
    probe.apply_translation([0.1 + 0.05 * np.sqrt(2) - 0.005, 0.05, 0.05])
    hits = scene.penetrations(probe)
    assert [n for n, _ in hits] == ["a"] and hits[0][1] == pytest.approx(0.005, abs=5e-4)


def test_walls_and_floor_are_named():
    walls = container_walls(BOX)
    assert tuple(walls) == WALL_NAMES
    scene = CollisionScene(BOX)
    assert scene.names == WALL_NAMES
    assert scene.penetrations(cube([0, 0, 0])) == []  # in the corner, touching three boxes
    assert [n for n, _ in scene.penetrations(cube([0.32, 0.1, 0.0]))] == ["wall x+"]
    assert [n for n, _ in scene.penetrations(cube([0.1, -0.02, -0.01]))] == ["floor", "wall y-"]
    assert scene.penetrations(cube([0.35, 0.1, 0.25])) == []  # above the rim: free (but not contained)


def test_add_remove_and_names():
    scene = CollisionScene()
    scene.add(body("a", [0, 0, 0]))
    scene.add(cube([0.2, 0, 0]), "b")
    assert scene.names == ("a", "b") and "a" in scene and list(scene) == ["a", "b"]
    with pytest.raises(InputError, match="already"):
        scene.add(body("a", [0.5, 0, 0]))
    with pytest.raises(InputError, match="name"):
        scene.add(cube([0, 0, 0]))
    scene.remove("a")
    assert scene.names == ("b",)
    assert scene.penetrations(cube([0.05, 0, 0])) == []
    with pytest.raises(KeyError):
        scene.remove("a")
    assert CollisionScene().min_distance(cube([0, 0, 0])) == (None, float("inf"))


def test_contained():
    assert contained(cube([0, 0, 0]), BOX)
    assert contained(cube([0.3, 0.2, 0.1]), BOX)
    assert contained(cube([0.3002, 0.2, 0.1]), BOX, tolerance=0.0005)
    assert not contained(cube([0.301, 0.2, 0.1]), BOX, tolerance=0.0005)
    assert not contained(cube([0.1, 0.1, 0.11]), BOX)  # sticks out of the top
    assert not contained(cube([-0.01, 0.1, 0.0]), BOX)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.001, 0.04))
def test_slab_overlap_depth_is_the_overlap(depth):
    a = cube([0, 0, 0])
    b = cube([0.1 - depth, 0, 0])
    assert penetration_depth(a, b, tolerance=float("inf")) == pytest.approx(depth, abs=1e-6)


LATTICE = st.tuples(st.integers(0, 6), st.integers(0, 6), st.integers(0, 6), st.integers(1, 4), st.integers(1, 4),
                    st.integers(1, 4))


def _lattice_box(spec):
    x, y, z, dx, dy, dz = (v * 0.02 for v in spec)
    return trimesh.creation.box(bounds=[[x, y, z], [x + dx, y + dy, z + dz]])


@settings(max_examples=40, deadline=None)
@given(LATTICE, LATTICE)
def test_axis_aligned_boxes_penetrate_iff_open_boxes_intersect(spec_a, spec_b):
    a, b = _lattice_box(spec_a), _lattice_box(spec_b)
    lo = np.maximum(a.bounds[0], b.bounds[0])
    hi = np.minimum(a.bounds[1], b.bounds[1])
    overlap = bool(np.all(hi - lo > 1e-9))
    scene = CollisionScene()
    scene.add(b, "b")
    assert bool(scene.penetrations(a)) == overlap


def test_ycb_pair_touching_versus_overlapping():
    import warnings

    from anyorder.model import Item
    from anyorder.oracle.geometry import place, resting_pose
    from anyorder.oracle.items import load_shape

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        can = load_shape(Item("can", "ycb:010_potted_meat_can"))
    rotation = can.resting[0]
    first = place(can, resting_pose(can, rotation, 0.1, 0.1))
    scene = CollisionScene(BOX)
    scene.add(first)
    top = float(first.mesh.bounds[1][2])
    above = place(can, resting_pose(can, rotation, 0.1, 0.1, floor=top + 0.001))
    assert scene.penetrations(above.mesh) == []
    sunk = place(can, resting_pose(can, rotation, 0.1, 0.1, floor=top - 0.02))
    assert [n for n, _ in scene.penetrations(sunk.mesh)] == ["can"]
    assert penetration_depth(first.mesh, sunk.mesh, tolerance=float("inf")) > 0.005
