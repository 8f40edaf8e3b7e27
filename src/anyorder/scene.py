"""Scenes of a packing that any viewer or simulator opens: glTF (GLB), OBJ, PLY scenes and MuJoCo models.

A scene holds the open-top container (its floor and four walls, node
``container``) and each item's own mesh (its file's geometry scaled to metres,
see :mod:`anyorder.poses`) at its user-frame pose, one node per item named by
its id.  :func:`placed_items` gives each item's mesh and pose,
:func:`packing_scene` builds the scene as a :class:`trimesh.Scene` (trimesh
writes the file: ``.glb``, ``.gltf``, ``.obj``, ``.ply``, ``.stl``),
:func:`write_steps` writes one scene per step of an arrival order (the items
in the box after each placement), and :func:`write_mjcf` writes a MuJoCo
model of the same scene: the container as static boxes, each item a free
body at its pose with its mesh and mass, ready to simulate.

Examples
--------
>>> import numpy as np
>>> from anyorder.model import Container, Item
>>> placed = placed_items({"a": Item("a", "box:0.1,0.1,0.1")}, {"a": np.eye(4)})
>>> scene = packing_scene(Container("c", 0.3, 0.2, 0.1), placed)
>>> sorted(scene.graph.nodes_geometry)
['a', 'container']
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from anyorder.errors import InputError
from anyorder.model import Container, Item
from anyorder.poses import quaternion_xyzw, user_matrix
from anyorder.scene_paths import check_mjcf_path, check_scene_path, mjcf_mesh_folder, step_paths

WALL = 0.005  # wall and floor thickness drawn outside the inner space, metres
_CONTAINER_COLOUR = [150, 150, 160, 90]
PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
            (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


def container_boxes(container: Container) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """(extents, centre) of the floor and the four walls, outside the inner space ``[0, L] x [0, W] x [0, H]``.

    Examples
    --------
    >>> container_boxes(Container("c", 0.3, 0.2, 0.1))[0][1]
    (0.15, 0.1, -0.0025)
    """
    length, width, height, t = container.length, container.width, container.height, WALL
    return [
        ((length + 2 * t, width + 2 * t, t), (length / 2, width / 2, -t / 2)),
        ((t, width + 2 * t, height), (-t / 2, width / 2, height / 2)),
        ((t, width + 2 * t, height), (length + t / 2, width / 2, height / 2)),
        ((length, t, height), (length / 2, -t / 2, height / 2)),
        ((length, t, height), (length / 2, width + t / 2, height / 2)),
    ]


def container_mesh(container: Container) -> trimesh.Trimesh:
    """The container's floor and walls as one mesh (container frame).

    Examples
    --------
    >>> container_mesh(Container("c", 0.3, 0.2, 0.1)).bounds[1].round(4).tolist()
    [0.305, 0.205, 0.1]
    """
    parts = []
    for extents, centre in container_boxes(container):
        box = trimesh.creation.box(extents=extents)
        box.apply_translation(centre)
        parts.append(box)
    return trimesh.util.concatenate(parts)


def item_mesh(item: Item) -> trimesh.Trimesh:
    """The item's own mesh in its file's frame, scaled to metres (what user-frame poses move).

    Examples
    --------
    >>> item_mesh(Item("b", "box:100,50,20", unit="mm")).extents.round(6).tolist()
    [0.1, 0.05, 0.02]
    """
    from anyorder.oracle.items import parse_source, source_mesh

    return source_mesh(parse_source(item.source), item.unit)


Placed = tuple[str, trimesh.Trimesh, np.ndarray]
"""One item in a scene: its id, its mesh and the (4, 4) pose of that mesh in the container frame."""


def placed_items(items: Mapping[str, Item], poses: Mapping[str, Any], order: Sequence[str] | None = None) -> list[Placed]:
    """Each item's own mesh (:func:`item_mesh`) at the user-frame pose of its local-frame pose.

    Parameters
    ----------
    items : mapping of id -> Item
    poses : mapping of id -> Pose or (4, 4)
        Local-frame poses, as plans store them.
    order : sequence of ids, optional
        Which items, in this order (default: all of ``poses``).

    Examples
    --------
    >>> pose = np.eye(4); pose[:3, 3] = [0.05, 0.05, 0.05]
    >>> [(v, m[:3, 3].tolist()) for v, _, m in placed_items({"a": Item("a", "box:0.1,0.1,0.1")}, {"a": pose})]
    [('a', [0.05, 0.05, 0.05])]
    """
    from anyorder.oracle.items import mesh_frame

    shown = list(order) if order is not None else list(poses)
    return [(v, item_mesh(items[v]), user_matrix(poses[v], mesh_frame(items[v]))) for v in shown]


def packing_scene(container: Container, placed: Sequence[Placed]) -> trimesh.Scene:
    """The container and the placed items as a scene, one node per item named by its id.

    Examples
    --------
    >>> from anyorder.model import Container, Item
    >>> pose = np.eye(4); pose[:3, 3] = [0.05, 0.05, 0.05]
    >>> placed = placed_items({"a": Item("a", "box:0.1,0.1,0.1")}, {"a": pose})
    >>> s = packing_scene(Container("c", 0.3, 0.2, 0.1), placed)
    >>> s.graph.get("a")[0][:3, 3].tolist()
    [0.05, 0.05, 0.05]
    """
    scene = trimesh.Scene()
    box = container_mesh(container)
    box.visual.face_colors = _CONTAINER_COLOUR
    scene.add_geometry(box, node_name="container", geom_name="container")
    for index, (v, mesh, matrix) in enumerate(placed):
        mesh = mesh.copy()
        mesh.visual.face_colors = [*PALETTE[index % len(PALETTE)], 255]
        scene.add_geometry(mesh, node_name=v, geom_name=v, transform=np.asarray(matrix, dtype=float))
    return scene


def write_scene(scene: trimesh.Scene, path: str | os.PathLike[str]) -> Path:
    """Export a scene; the format follows the suffix (GLB keeps nodes and transforms).

    Examples
    --------
    >>> import tempfile, os
    >>> from anyorder.model import Container
    >>> out = write_scene(packing_scene(Container("c", 0.3, 0.2, 0.1), []), os.path.join(tempfile.mkdtemp(), "b.glb"))
    >>> out.stat().st_size > 0
    True
    """
    path = Path(path)
    check_scene_path(path)
    scene.export(str(path))
    return path


def write_steps(container: Container, placed: Sequence[Placed], path: str | os.PathLike[str]) -> list[Path]:
    """One scene per placement, in order: step k shows the first k items placed.

    Examples
    --------
    >>> import tempfile, os
    >>> from anyorder.model import Container, Item
    >>> pose = np.eye(4); pose[:3, 3] = [0.05, 0.05, 0.05]
    >>> placed = placed_items({"a": Item("a", "box:0.1,0.1,0.1")}, {"a": pose})
    >>> [p.name for p in write_steps(Container("c", 0.3, 0.2, 0.1), placed, os.path.join(tempfile.mkdtemp(), "p.glb"))]
    ['p-step01.glb']
    """
    check_scene_path(path)
    paths = step_paths(path, len(placed))
    for k, out in enumerate(paths, start=1):
        write_scene(packing_scene(container, placed[:k]), out)
    return paths


# --- MuJoCo ------------------------------------------------------------------


def _numbers(values: Any) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def mjcf_model(container: Container, placed: Sequence[Placed], mesh_dir: str,
               masses: Mapping[str, float] | None = None, friction: float = 0.5) -> ET.Element:
    """The MJCF ``<mujoco>`` element of a packing (meshes referenced as ``mesh_dir/NNN_ID.stl``).

    Each item is a body with a free joint at its pose (MuJoCo's quaternions
    are scalar-first ``w x y z``) holding its mesh; MuJoCo puts a mesh geom at
    the mesh's inertial frame, so the body frame is the mesh's own frame,
    exactly as the pose says.

    Examples
    --------
    >>> from anyorder.model import Container, Item
    >>> placed = placed_items({"a": Item("a", "box:0.1,0.1,0.1")}, {"a": np.eye(4)})
    >>> [b.get("name") for b in mjcf_model(Container("c", 0.3, 0.2, 0.1), placed, "m").iter("body")]
    ['a']
    """
    root = ET.Element("mujoco", model=f"anyorder-{container.name}")
    ET.SubElement(root, "compiler", angle="radian", meshdir=mesh_dir)
    ET.SubElement(root, "option", gravity="0 0 -9.81", timestep="0.002")
    asset = ET.SubElement(root, "asset")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos=_numbers([container.length / 2, container.width / 2, 2.0]), dir="0 0 -1")
    for k, (extents, centre) in enumerate(container_boxes(container)):
        ET.SubElement(world, "geom", name=f"container_{k}", type="box", size=_numbers(np.asarray(extents) / 2),
                      pos=_numbers(centre), rgba="0.6 0.6 0.65 0.4", friction=f"{friction:g} 0.005 0.0001")
    for index, (v, _, matrix) in enumerate(placed):
        ET.SubElement(asset, "mesh", name=f"mesh_{index}", file=f"{_file_stem(v, index)}.stl")
        matrix = np.asarray(matrix, dtype=float)
        qx, qy, qz, qw = quaternion_xyzw(matrix[:3, :3])
        body = ET.SubElement(world, "body", name=v, pos=_numbers(matrix[:3, 3]), quat=_numbers([qw, qx, qy, qz]))
        ET.SubElement(body, "freejoint", name=f"{v}_joint")
        colour = np.asarray(PALETTE[index % len(PALETTE)]) / 255.0
        geom = ET.SubElement(body, "geom", name=f"{v}_geom", type="mesh", mesh=f"mesh_{index}",
                             rgba=_numbers([*colour, 1.0]), friction=f"{friction:g} 0.005 0.0001")
        if masses and v in masses:
            geom.set("mass", f"{float(masses[v]):.9g}")
    return root


def _file_stem(item_id: str, index: int) -> str:
    """A file name for an item's mesh: its id made safe, prefixed by its index so that names never collide."""
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in item_id)
    return f"{index:03d}_{safe}"


def write_mjcf(container: Container, placed: Sequence[Placed], path: str | os.PathLike[str],
               masses: Mapping[str, float] | None = None, friction: float = 0.5) -> Path:
    """Write a MuJoCo model of the packing to ``path`` and its meshes to ``PATH_meshes/``.

    Examples
    --------
    >>> import tempfile, os
    >>> from anyorder.model import Container, Item
    >>> placed = placed_items({"a": Item("a", "box:0.1,0.1,0.1")}, {"a": np.eye(4)})
    >>> out = write_mjcf(Container("c", 0.3, 0.2, 0.1), placed, os.path.join(tempfile.mkdtemp(), "packing.xml"))
    >>> sorted(p.name for p in (out.parent / "packing_meshes").iterdir())
    ['000_a.stl']
    """
    path = Path(path)
    check_mjcf_path(path)
    mesh_dir = mjcf_mesh_folder(path)
    mesh_dir.mkdir(exist_ok=True)
    for index, (v, mesh, _) in enumerate(placed):
        mesh.export(str(mesh_dir / f"{_file_stem(v, index)}.stl"))
    root = mjcf_model(container, placed, mesh_dir.name, masses, friction)
    ET.indent(root)
    path.write_text(ET.tostring(root, encoding="unicode") + "\n")
    return path
