"""The certificate format, ``anyorder-certificate/1``: versioned JSON, self-contained.

A certificate holds everything needed to recheck a guarantee with no other file
(a mesh may instead be a file shipped beside it, pinned by its SHA-256)::

    {"format": "anyorder-certificate/1",
     "claim": {"kind": "ndop" | "qop", "buffer": k, "classes": {...} | null},
     "items": [{"id", "source", "class", "mass", "mesh": {...}}, ...],
     "container": {"name", "length", "width", "height"},
     "geometry": true,            false: plans of an abstract oracle, poses are slots
     "gripper": {...} | null, "physics": {"mu", "contact_margin", "penetration_tolerance"} | null,
     "plans": [{"order", "poses": {id: 4x4}, "cdg": [[u, v], ...], "grasps": {id: [x, y, z]}}, ...],
     "coverage_proof": {"kind": "drup", "cnf": NAME, "lines": [...]} | {"kind": "search-tree", "tree": {...}},
     "policy": {"root": NODE} | null,
     "solver": {...}}                informational only; the checker ignores it

A refuted attempt is written as ``anyorder-attempt/1`` with the counterexample
that could not be packed.  This module only encodes, decodes and checks the
shape of the JSON; :mod:`anyorder.proofs.check` decides validity.
"""

from __future__ import annotations

import base64
import hashlib
import json
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from anyorder.errors import InputError
from anyorder.model import Pose

FORMAT = "anyorder-certificate/1"
ATTEMPT_FORMAT = "anyorder-attempt/1"
MESH_ENCODING = "zlib-base64-f64-i32/1"


class CertificateUnreadable(InputError):
    """The file is not a certificate at all (exit 2), as opposed to a rejected one (exit 1)."""


def encode_mesh(vertices: np.ndarray, faces: np.ndarray) -> dict[str, Any]:
    """Inline mesh data: little-endian float64 vertices and int32 faces, zlib, base64.

    Examples
    --------
    >>> m = encode_mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]))
    >>> m["vertex_count"], m["face_count"]
    (3, 1)
    """
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.ascontiguousarray(faces, dtype="<i4")
    raw = v.tobytes() + f.tobytes()
    return {
        "encoding": MESH_ENCODING,
        "vertex_count": int(v.shape[0]),
        "face_count": int(f.shape[0]),
        "data": base64.b64encode(zlib.compress(raw, 9)).decode("ascii"),
        "sha256": hashlib.sha256(raw).hexdigest(),
    }


def decode_mesh(entry: Mapping[str, Any], base_dir: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The (V, 3) float vertices and (F, 3) int faces of a certificate mesh entry.

    Raises
    ------
    CertificateUnreadable
        On a bad encoding, a hash mismatch, or a missing side file.
    """
    if "file" in entry:
        return _mesh_file(entry, base_dir)
    if entry.get("encoding") != MESH_ENCODING:
        raise CertificateUnreadable(f"unknown mesh encoding {entry.get('encoding')!r}")
    try:
        raw = zlib.decompress(base64.b64decode(entry["data"], validate=True))
        nv, nf = int(entry["vertex_count"]), int(entry["face_count"])
    except (KeyError, ValueError, TypeError, zlib.error) as exc:
        raise CertificateUnreadable(f"mesh data cannot be decoded: {exc.__class__.__name__}") from None
    if len(raw) != nv * 24 + nf * 12:
        raise CertificateUnreadable("mesh data has the wrong length")
    if hashlib.sha256(raw).hexdigest() != entry.get("sha256"):
        raise CertificateUnreadable("mesh data does not match its SHA-256")
    vertices = np.frombuffer(raw[: nv * 24], dtype="<f8").reshape(nv, 3).copy()
    faces = np.frombuffer(raw[nv * 24:], dtype="<i4").reshape(nf, 3).astype(np.int64)
    return vertices, faces


def _mesh_file(entry: Mapping[str, Any], base_dir: Path | None) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    path = (base_dir or Path(".")) / str(entry["file"])
    try:
        data = path.read_bytes()
    except OSError:
        raise CertificateUnreadable(f"mesh file {str(path)!r} shipped with the certificate is missing") from None
    if hashlib.sha256(data).hexdigest() != entry.get("sha256"):
        raise CertificateUnreadable(f"mesh file {str(path)!r} does not match its SHA-256")
    mesh = trimesh.load_mesh(path, process=False)
    return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)


def pose_from_json(data: Any) -> Pose:
    """A pose from a (4, 4) nested list; the checker tests rigidity separately."""
    arr = np.asarray(data, dtype=float)
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise CertificateUnreadable("a pose must be a finite 4 x 4 matrix")
    return Pose.from_matrix(arr)


def save_certificate(data: Mapping[str, Any], path: str | Path) -> None:
    """Write a certificate (or attempt) as JSON."""
    Path(path).write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


def load_certificate(path: str | Path) -> dict[str, Any]:
    """Read a certificate file; :class:`CertificateUnreadable` if it is not one.

    The check of the top-level shape is deliberately shallow: anything past it is
    the checker's to judge (and reject with reasons).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CertificateUnreadable(f"certificate {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CertificateUnreadable(f"cannot read {str(p)!r}: {exc.__class__.__name__}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CertificateUnreadable(f"{str(p)!r} is not valid JSON (truncated?): {exc.msg} at line {exc.lineno}") from None
    if not isinstance(data, dict) or data.get("format") not in (FORMAT, ATTEMPT_FORMAT):
        found = data.get("format") if isinstance(data, dict) else None
        raise CertificateUnreadable(f"{str(p)!r} is not an anyorder certificate (format {found!r}, expected {FORMAT!r})")
    return data
