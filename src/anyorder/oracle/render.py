"""Pictures of a packed container: a view from above and one from the side.

Both views are orthographic projections of the item meshes drawn back to
front (painter's algorithm over triangles), each item in its own colour and
shaded by how squarely its faces look at the viewer, labelled with its id and
its place in the packing order, inside the container's outline; a legend
names the items in packing order.  Rendering
uses matplotlib's Agg backend, so it needs no display.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402

from anyorder.model import Container, Item, ItemId, Plan  # noqa: E402
from anyorder.oracle.bodies import PlacedBody  # noqa: E402

_PALETTE = plt.get_cmap("tab20").colors


def plan_bodies(plan: Plan, items: Sequence[Item]) -> dict[ItemId, PlacedBody]:
    """The plan's items at their poses, in packing order.

    Examples
    --------
    >>> from anyorder.model import CDG, Pose
    >>> plan = Plan(("a",), {"a": Pose(Pose.identity().rotation, (0.05, 0.05, 0.05))}, CDG(("a",)))
    >>> body = plan_bodies(plan, [Item("a", "box:0.1,0.1,0.1")])["a"]
    >>> body.mesh.bounds.round(3).tolist()
    [[0.0, 0.0, 0.0], [0.1, 0.1, 0.1]]
    """
    from anyorder.oracle.geometry import place
    from anyorder.oracle.items import load_shape

    by_id = {it.id: it for it in items}
    return {v: place(load_shape(by_id[v]), plan.poses[v]) for v in plan.order}


def _view(
    ax, bodies: Sequence[PlacedBody], colours: Sequence, axes: tuple[int, int], depth: int, towards: float
) -> None:
    """Draw the bodies projected on ``axes``, seen along axis ``depth`` from its + side (``towards`` +1) or - side."""
    polys, face_colours, keys = [], [], []
    light = np.zeros(3)
    light[depth] = towards
    for body, colour in zip(bodies, colours):
        tris = np.asarray(body.mesh.triangles)
        normals = np.asarray(body.mesh.face_normals)
        facing = normals @ light > 0
        tris, normals = tris[facing], normals[facing]
        shade = 0.45 + 0.55 * np.clip(normals @ light, 0, 1)
        base = np.asarray(colour[:3])
        polys.append(tris[:, :, list(axes)])
        face_colours.append(np.clip(base[None, :] * shade[:, None], 0, 1))
        keys.append(towards * tris[:, :, depth].mean(axis=1))
    if not polys:
        return
    polys_all = np.concatenate(polys)
    colours_all = np.concatenate(face_colours)
    order = np.argsort(np.concatenate(keys), kind="stable")
    ax.add_collection(
        PolyCollection(polys_all[order], facecolors=colours_all[order], edgecolors=colours_all[order], linewidths=0.2)
    )


def _labels(ax, bodies: Sequence[PlacedBody], axes: tuple[int, int], depth: int, towards: float) -> None:
    for rank, body in enumerate(bodies, start=1):
        verts = np.asarray(body.mesh.vertices)
        centre = (verts.min(axis=0) + verts.max(axis=0)) / 2
        ax.text(
            centre[axes[0]], centre[axes[1]], str(rank), ha="center", va="center", fontsize=8,
            zorder=10 + towards * centre[depth],
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.4", "alpha": 0.85},
        )


def render_bodies(
    bodies: Sequence[PlacedBody] | Mapping[ItemId, PlacedBody],
    container: Container,
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
) -> Path:
    """Write a PNG of the bodies in the container: top view and side view.

    Parameters
    ----------
    bodies : sequence or mapping of PlacedBody
        In packing order (labels show each body's rank in it).
    container : Container
    path : path
        The PNG to write (overwritten; the command line guards user files).
    title : str, optional

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile, os, trimesh
    >>> box = trimesh.creation.box((0.1, 0.1, 0.05))
    >>> box.apply_translation((0.05, 0.05, 0.025))
    <trimesh.Trimesh(vertices.shape=(8, 3), faces.shape=(12, 3))>
    >>> out = render_bodies([PlacedBody("a", box, 1.0, box.center_mass)], Container("c", 0.3, 0.2, 0.1),
    ...                     os.path.join(tempfile.mkdtemp(), "a.png"))
    >>> out.stat().st_size > 0
    True
    """
    bodies = list(bodies.values()) if isinstance(bodies, Mapping) else list(bodies)
    colours = [_PALETTE[(2 * k) % 20 + (k // 10) % 2] for k in range(len(bodies))]
    L, W, H = container.length, container.width, container.height
    width_ratio = max(L, 1e-9)
    fig, (top, side) = plt.subplots(
        1, 2, figsize=(12.5, 5.2), gridspec_kw={"width_ratios": [width_ratio, width_ratio]}, constrained_layout=True
    )
    top_extent = max(W, H)
    for ax, axes, depth, towards, upright, name in (
        (top, (0, 1), 2, 1.0, W, "from above (x right, y up)"),
        (side, (0, 2), 1, -1.0, H, "from the side (x right, z up)"),
    ):
        _view(ax, bodies, colours, axes, depth, towards)
        _labels(ax, bodies, axes, depth, towards)
        ax.add_patch(Rectangle((0, 0), L, upright, fill=False, ec="black", lw=1.6, zorder=20))
        pad = 0.04 * max(L, top_extent)
        ax.set_xlim(-pad, L + pad)
        ax.set_ylim(-pad, top_extent + pad)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("m")
        ax.grid(alpha=0.25)
    if bodies:
        handles = [
            Patch(facecolor=c, edgecolor="0.3", label=f"{k}. {b.id}") for k, (b, c) in enumerate(zip(bodies, colours), 1)
        ]
        fig.legend(handles=handles, loc="outside right upper", fontsize=8, title="packing order", title_fontsize=9)
    fig.suptitle(title or f"container {container.name} ({L:.3f} x {W:.3f} x {H:.3f} m), {len(bodies)} items")
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def render_plan(
    plan: Plan, items: Sequence[Item], container: Container, path: str | os.PathLike[str], *, title: str | None = None
) -> Path:
    """Write a PNG of a plan's packed container (see :func:`render_bodies`).

    Examples
    --------
    >>> import tempfile, os
    >>> from anyorder.model import CDG, Pose
    >>> plan = Plan(("a",), {"a": Pose(Pose.identity().rotation, (0.05, 0.05, 0.05))}, CDG(("a",)))
    >>> out = render_plan(plan, [Item("a", "box:0.1,0.1,0.1")], Container("c", 0.3, 0.2, 0.2),
    ...                   os.path.join(tempfile.mkdtemp(), "plan.png"))
    >>> out.suffix
    '.png'
    """
    return render_bodies(plan_bodies(plan, items), container, path, title=title)
