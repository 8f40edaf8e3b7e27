"""The certificate format, ``anyorder-certificate/1``: versioned JSON, self-contained.

A certificate holds everything needed to recheck a guarantee with no other file
(a mesh is binary PLY bytes inside it, or a PLY file shipped beside it, pinned by
its SHA-256)::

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
import os
import re
import stat
import zlib
from collections.abc import Mapping
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

import numpy as np

from anyorder.errors import InputError
from anyorder.model import Pose
from anyorder.proofs.bounds import MAX_MESH_BYTES, MAX_MESH_ELEMENTS, read_bounded_json

FORMAT = "anyorder-certificate/1"
ATTEMPT_FORMAT = "anyorder-attempt/1"
MESH_ENCODING = "ply-base64/1"
ZLIB_MESH_ENCODING = "zlib-base64-f64-i32/1"  # older certificates; still read, within the same limits


class CertificateUnreadable(InputError):
    """The file is not a certificate at all (exit 2), as opposed to a rejected one (exit 1)."""


def ply_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """A triangle mesh as binary little-endian PLY: float64 x, y, z, and uchar-int32 index lists.

    Examples
    --------
    >>> ply_bytes(np.zeros((3, 3)), np.array([[0, 1, 2]]))[:3]
    b'ply'
    """
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.ascontiguousarray(faces, dtype="<i4")
    header = _PLY_HEADER.format(nv=len(v), nf=len(f)).encode("ascii")
    rows = np.empty(len(f), dtype=_PLY_FACE)
    rows["n"] = 3
    rows["v"] = f
    return header + v.tobytes() + rows.tobytes()


def read_ply_bytes(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """The vertices and faces of :func:`ply_bytes` output; anything else is refused before allocating.

    The header must be exactly the one :func:`ply_bytes` writes, with counts within
    :data:`~anyorder.proofs.bounds.MAX_MESH_ELEMENTS`, and the body exactly as long as they say.

    Raises
    ------
    CertificateUnreadable

    Examples
    --------
    >>> v, f = read_ply_bytes(ply_bytes(np.eye(3), np.array([[0, 1, 2]])))
    >>> v.shape, f.tolist()
    ((3, 3), [[0, 1, 2]])
    """
    end = data.find(b"end_header\n", 0, 512)
    if not data.startswith(b"ply\n") or end < 0:
        raise CertificateUnreadable("mesh data is not a binary PLY mesh")
    body_start = end + len(b"end_header\n")
    match = _PLY_PATTERN.fullmatch(data[:body_start].decode("ascii", "replace"))
    if match is None:
        raise CertificateUnreadable("mesh data has an unexpected PLY header (expected float64 x y z and "
                                    "uchar int32 index lists, binary little-endian)")
    nv, nf = int(match["nv"]), int(match["nf"])
    if nv > MAX_MESH_ELEMENTS or nf > MAX_MESH_ELEMENTS:
        raise CertificateUnreadable(f"mesh data has more than {MAX_MESH_ELEMENTS} vertices or faces")
    if len(data) - body_start != nv * 24 + nf * _PLY_FACE.itemsize:
        raise CertificateUnreadable("mesh data has the wrong length for its PLY header")
    vertices = np.frombuffer(data, dtype="<f8", count=nv * 3, offset=body_start).reshape(nv, 3).copy()
    rows = np.frombuffer(data, dtype=_PLY_FACE, count=nf, offset=body_start + nv * 24)
    if nf and not np.all(rows["n"] == 3):
        raise CertificateUnreadable("mesh data has faces that are not triangles")
    return vertices, rows["v"].astype(np.int64)


_PLY_HEADER = ("ply\nformat binary_little_endian 1.0\nelement vertex {nv}\nproperty double x\nproperty double y\n"
               "property double z\nelement face {nf}\nproperty list uchar int vertex_indices\nend_header\n")
_PLY_PATTERN = re.compile(re.escape(_PLY_HEADER).replace(r"\{nv\}", r"(?P<nv>\d{1,9})")
                          .replace(r"\{nf\}", r"(?P<nf>\d{1,9})"))
_PLY_FACE = np.dtype([("n", "u1"), ("v", "<i4", (3,))])


def encode_mesh(vertices: np.ndarray, faces: np.ndarray) -> dict[str, Any]:
    """Inline mesh data: binary PLY bytes (a standard format any mesh tool reads), base64, and their SHA-256.

    Examples
    --------
    >>> m = encode_mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]))
    >>> m["encoding"], m["vertex_count"], m["face_count"]
    ('ply-base64/1', 3, 1)
    """
    raw = ply_bytes(vertices, faces)
    return {
        "encoding": MESH_ENCODING,
        "vertex_count": int(len(vertices)),
        "face_count": int(len(faces)),
        "data": base64.b64encode(raw).decode("ascii"),
        "sha256": hashlib.sha256(raw).hexdigest(),
    }


def decode_mesh(entry: Mapping[str, Any], base_dir: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The (V, 3) float vertices and (F, 3) int faces of a certificate mesh entry.

    Every size is bounded before the memory is spent: the base64 text, the bytes it decodes to
    (and, for the older zlib encoding, the bytes it inflates to), and the counts in the data.

    Raises
    ------
    CertificateUnreadable
        On a bad encoding, a hash mismatch, a size past the limits, or a mesh file that is not
        shipped beside the certificate (see :func:`read_mesh_file`).
    """
    if not isinstance(entry, Mapping):
        raise CertificateUnreadable("a mesh entry must be an object")
    if "file" in entry:
        return read_mesh_file(entry, base_dir)
    encoding = entry.get("encoding")
    if encoding not in (MESH_ENCODING, ZLIB_MESH_ENCODING):
        raise CertificateUnreadable(f"unknown mesh encoding {str(encoding)[:40]!r}")
    text = entry.get("data")
    if not isinstance(text, str) or len(text) > (MAX_MESH_BYTES // 3 + 1) * 4:
        raise CertificateUnreadable(f"mesh data must be base64 text of at most {MAX_MESH_BYTES} bytes")
    try:
        packed = base64.b64decode(text, validate=True)
    except ValueError:
        raise CertificateUnreadable("mesh data is not base64") from None
    if encoding == ZLIB_MESH_ENCODING:
        return _inflate_old_mesh(entry, packed)
    _match_hash(packed, entry.get("sha256"), "mesh data")
    return read_ply_bytes(packed)


def _match_hash(data: bytes, expected: Any, what: str) -> None:
    if not isinstance(expected, str) or hashlib.sha256(data).hexdigest() != expected.lower():
        raise CertificateUnreadable(f"{what} does not match its SHA-256")


def _inflate_old_mesh(entry: Mapping[str, Any], packed: bytes) -> tuple[np.ndarray, np.ndarray]:
    """The older ``zlib-base64-f64-i32/1`` entries: inflated only up to the size their counts declare."""
    nv, nf = entry.get("vertex_count"), entry.get("face_count")
    if not all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n <= MAX_MESH_ELEMENTS for n in (nv, nf)):
        raise CertificateUnreadable(f"mesh vertex and face counts must be whole numbers up to {MAX_MESH_ELEMENTS}")
    size = nv * 24 + nf * 12
    inflate = zlib.decompressobj()
    try:
        raw = inflate.decompress(packed, size + 1)
    except zlib.error as exc:
        raise CertificateUnreadable(f"mesh data cannot be decoded: {exc.__class__.__name__}") from None
    if len(raw) != size or inflate.unconsumed_tail or not inflate.eof:
        raise CertificateUnreadable("mesh data has the wrong length")
    _match_hash(raw, entry.get("sha256"), "mesh data")
    vertices = np.frombuffer(raw[: nv * 24], dtype="<f8").reshape(nv, 3).copy()
    faces = np.frombuffer(raw[nv * 24:], dtype="<i4").reshape(nf, 3).astype(np.int64)
    return vertices, faces


def read_mesh_file(entry: Mapping[str, Any], base_dir: Path | None) -> tuple[np.ndarray, np.ndarray]:
    """A mesh shipped beside a certificate: ``{"file": NAME, "sha256": HEX}``, NAME a PLY of :func:`ply_bytes`.

    The certificate is untrusted, so the file must be a relative path to a regular file inside the
    certificate's folder (no ``..``, no absolute path, no link leading out, no FIFO or device), at most
    :data:`~anyorder.proofs.bounds.MAX_MESH_BYTES`, and it is streamed through the hash before it is parsed.
    A missing file and a file of another hash get the same message, so a certificate cannot probe
    which paths exist.

    Raises
    ------
    CertificateUnreadable
    """
    name, expected = entry.get("file"), entry.get("sha256")
    if not isinstance(name, str) or not name or len(name) > 255:
        raise CertificateUnreadable("a mesh file must be named by a relative path")
    rel = PurePosixPath(name)
    if rel.is_absolute() or PureWindowsPath(name).drive or ".." in rel.parts or "\\" in name:
        raise CertificateUnreadable(f"mesh file {name!r} is not a relative path inside the certificate's folder")
    if not isinstance(expected, str) or not _HEX64.fullmatch(expected):
        raise CertificateUnreadable(f"mesh file {name!r} has no SHA-256 to check it against")
    folder = (base_dir or Path(".")).resolve()
    unavailable = CertificateUnreadable(f"mesh file {name!r} is not beside the certificate or does not match its "
                                        "SHA-256")
    path = (folder / rel).resolve()
    if folder not in path.parents:
        raise CertificateUnreadable(f"mesh file {name!r} is not a relative path inside the certificate's folder")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        raise unavailable from None
    with os.fdopen(fd, "rb") as fh:
        info = os.fstat(fh.fileno())
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_MESH_BYTES:
            raise unavailable
        digest, chunks, total = hashlib.sha256(), [], 0
        while chunk := fh.read(1 << 20):
            total += len(chunk)
            if total > MAX_MESH_BYTES:
                raise unavailable
            digest.update(chunk)
            chunks.append(chunk)
    if digest.hexdigest() != expected.lower():
        raise unavailable
    return read_ply_bytes(b"".join(chunks))


_HEX64 = re.compile(r"[0-9a-fA-F]{64}")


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
        data = read_bounded_json(p, "certificate")
    except InputError as exc:
        raise CertificateUnreadable(str(exc)) from None
    if not isinstance(data, dict) or data.get("format") not in (FORMAT, ATTEMPT_FORMAT):
        found = data.get("format") if isinstance(data, dict) else None
        raise CertificateUnreadable(f"{str(p)!r} is not an anyorder certificate (format {found!r}, expected {FORMAT!r})")
    return data
