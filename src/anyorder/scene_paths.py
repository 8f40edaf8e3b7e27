"""The names of the files a scene export writes, checked before any work (no mesh library needed).

The command line refuses a bad ``--scene`` or ``--mjcf`` name and lists every
file it would write before it loads an item; :mod:`anyorder.scene` writes them.

Examples
--------
>>> [p.name for p in step_paths("packing.glb", 2)], mjcf_mesh_folder("out/packing.xml").name
(['packing-step01.glb', 'packing-step02.glb'], 'packing_meshes')
"""

from __future__ import annotations

import os
from pathlib import Path

from anyorder.errors import InputError

SCENE_SUFFIXES = (".glb", ".gltf", ".obj", ".ply", ".stl")


def check_scene_path(path: str | os.PathLike[str]) -> None:
    """Refuse a scene file name trimesh cannot write (``.glb``, ``.gltf``, ``.obj``, ``.ply``, ``.stl``).

    Examples
    --------
    >>> check_scene_path("packing.glb")
    """
    if Path(path).suffix.lower() not in SCENE_SUFFIXES:
        raise InputError(f"a scene file must end in {', '.join(SCENE_SUFFIXES)}, got {str(path)!r}")


def check_mjcf_path(path: str | os.PathLike[str]) -> None:
    """Refuse a MuJoCo model file name that does not end in ``.xml``.

    Examples
    --------
    >>> check_mjcf_path("packing.xml")
    """
    if Path(path).suffix.lower() != ".xml":
        raise InputError(f"a MuJoCo model file must end in .xml, got {str(path)!r}")


def step_paths(path: str | os.PathLike[str], count: int) -> list[Path]:
    """The files of a step series: ``packing.glb`` -> ``packing-step01.glb``, ...

    Examples
    --------
    >>> [p.name for p in step_paths("packing.glb", 2)]
    ['packing-step01.glb', 'packing-step02.glb']
    """
    path = Path(path)
    digits = max(2, len(str(count)))
    return [path.with_name(f"{path.stem}-step{k:0{digits}d}{path.suffix}") for k in range(1, count + 1)]


def mjcf_mesh_folder(path: str | os.PathLike[str]) -> Path:
    """The folder a MuJoCo model's meshes are written to: ``packing.xml`` -> ``packing_meshes/``.

    Examples
    --------
    >>> mjcf_mesh_folder("out/packing.xml").as_posix()
    'out/packing_meshes'
    """
    path = Path(path)
    return path.with_name(f"{path.stem}_meshes")
