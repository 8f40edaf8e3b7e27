"""Pictures of a packed container: a view from above, one from the side, and the dependency graph.

Both views are orthographic projections of the item meshes drawn back to
front (painter's algorithm over triangles), each item in its own colour and
shaded by how squarely its faces look at the viewer, inside the container's
outline; each view has its own range (the side view spans the container's
height).  Every item carries its place in the packing order in a label drawn
above all items; labels that would overlap are pushed apart and tied to their
item by a thin line.  With a CDG, a third panel draws it (item u before v as
an arrow, layered by precedence); a legend names the items in packing order.
:func:`render_steps` draws an arrival order step by step (the top view after
each placement).  Rendering uses matplotlib's Agg backend, so it needs no
display.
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


def label_positions(anchors: np.ndarray, separation: float, rounds: int = 200) -> np.ndarray:
    """Spread label positions so that no two are closer than ``separation``, each staying near its anchor.

    Examples
    --------
    >>> spread = label_positions(np.array([[0.0, 0.0], [0.001, 0.0]]), 0.02)
    >>> bool(np.linalg.norm(spread[0] - spread[1]) >= 0.02 - 1e-9)
    True
    """
    pos = np.asarray(anchors, dtype=float).copy()
    n = len(pos)
    rng = np.random.default_rng(0)
    for _ in range(rounds):
        moved = False
        for i in range(n):
            for j in range(i + 1, n):
                d = pos[j] - pos[i]
                dist = float(np.hypot(*d))
                if dist >= separation - 1e-12:
                    continue
                direction = d / dist if dist > 1e-12 else rng.normal(size=2) / np.sqrt(2)
                push = (separation - dist) / 2 + 1e-9
                pos[i] -= direction * push
                pos[j] += direction * push
                moved = True
        if not moved:
            break
    return pos


def _labels(ax, bodies: Sequence[PlacedBody], axes: tuple[int, int], separation: float) -> None:
    """Rank labels above every item; crowded ones pushed apart and tied to their item by a line."""
    anchors = []
    for body in bodies:
        verts = np.asarray(body.mesh.vertices)
        centre = (verts.min(axis=0) + verts.max(axis=0)) / 2
        anchors.append([centre[axes[0]], centre[axes[1]]])
    if not anchors:
        return
    anchors_arr = np.asarray(anchors)
    spread = label_positions(anchors_arr, separation)
    for rank, (anchor, where) in enumerate(zip(anchors_arr, spread), start=1):
        if np.hypot(*(where - anchor)) > 1e-6:
            ax.plot([anchor[0], where[0]], [anchor[1], where[1]], color="0.25", lw=0.7, zorder=30)
            ax.plot([anchor[0]], [anchor[1]], "o", color="0.25", ms=2, zorder=30)
        ax.text(where[0], where[1], str(rank), ha="center", va="center", fontsize=8, zorder=40,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.3", "alpha": 0.95})


def _cdg_panel(ax, order: Sequence[ItemId], edges: Sequence[tuple[ItemId, ItemId]], colours: Sequence) -> None:
    """The CDG: items (numbered in packing order) layered by precedence, an arrow for each u-before-v edge."""
    import networkx as nx

    graph = nx.DiGraph()
    graph.add_nodes_from(order)
    graph.add_edges_from(edges)
    rank = {v: k for k, v in enumerate(order, start=1)}
    layers = list(nx.topological_generations(graph))
    pos = {}
    for x, layer in enumerate(layers):
        layer = sorted(layer, key=rank.get)
        for y, v in enumerate(layer):
            pos[v] = (x, -(y - (len(layer) - 1) / 2))
    colour_of = dict(zip(order, colours))
    for u, v in edges:
        ax.annotate("", xy=pos[v], xytext=pos[u],
                    arrowprops={"arrowstyle": "-|>", "color": "0.3", "lw": 1.0, "shrinkA": 11, "shrinkB": 11})
    for v, (x, y) in pos.items():
        ax.scatter([x], [y], s=420, color=colour_of[v], edgecolors="0.2", zorder=3)
        ax.text(x, y, str(rank[v]), ha="center", va="center", fontsize=8, zorder=4,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
    xs = [p[0] for p in pos.values()] or [0]
    ys = [p[1] for p in pos.values()] or [0]
    ax.set_xlim(min(xs) - 0.7, max(xs) + 0.7)
    ax.set_ylim(min(ys) - 0.9, max(ys) + 0.9)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title("dependency graph (u -> v: u before v)" if edges else "dependency graph: no edges (any order)",
                 fontsize=10)


def render_bodies(
    bodies: Sequence[PlacedBody] | Mapping[ItemId, PlacedBody],
    container: Container,
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    cdg: Sequence[tuple[ItemId, ItemId]] | None = None,
) -> Path:
    """Write a PNG of the bodies in the container: top view, side view and (given ``cdg``) the dependency graph.

    Parameters
    ----------
    bodies : sequence or mapping of PlacedBody
        In packing order (labels show each body's rank in it).
    container : Container
    path : path
        The PNG to write (overwritten; the command line guards user files).
    title : str, optional
    cdg : list of (u, v), optional
        The plan's CDG edges; drawn in a third panel.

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
    colours = _colours(len(bodies))
    L, W, H = container.length, container.width, container.height
    panels = 3 if cdg is not None else 2
    fig, axs = plt.subplots(1, panels, figsize=(6.0 * panels + 0.5, 5.2), constrained_layout=True)
    top, side = axs[0], axs[1]
    pad = 0.04 * max(L, W, H)
    for ax, axes, depth, towards, upright, name in (
        (top, (0, 1), 2, 1.0, W, "from above (x right, y up)"),
        (side, (0, 2), 1, -1.0, H, "from the side (x right, z up)"),
    ):
        _view(ax, bodies, colours, axes, depth, towards)
        _labels(ax, bodies, axes, 0.06 * max(L, upright))
        ax.add_patch(Rectangle((0, 0), L, upright, fill=False, ec="black", lw=1.6, zorder=20))
        ax.set_xlim(-pad, L + pad)
        ax.set_ylim(-pad, upright + pad)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("m")
        ax.grid(alpha=0.25)
    if cdg is not None:
        _cdg_panel(axs[2], [b.id for b in bodies], list(cdg), colours)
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
    return render_bodies(plan_bodies(plan, items), container, path, title=title,
                         cdg=[tuple(e) for e in plan.cdg.to_json()])  # type: ignore[misc]


def _colours(count: int) -> list:
    return [_PALETTE[(2 * k) % 20 + (k // 10) % 2] for k in range(count)]


def render_steps(
    bodies: Sequence[PlacedBody], container: Container, path: str | os.PathLike[str], *, title: str | None = None,
    labels: Sequence[str] | None = None, columns: int = 4,
) -> Path:
    """Write a PNG of an arrival order step by step: the top view after each placement.

    Parameters
    ----------
    bodies : sequence of PlacedBody
        In the order they are placed.
    labels : sequence of str, optional
        One caption per step (default ``"k. place ID"``).

    Examples
    --------
    >>> import tempfile, os, trimesh
    >>> box = trimesh.creation.box(bounds=[[0, 0, 0], [0.1, 0.1, 0.05]])
    >>> out = render_steps([PlacedBody("a", box, 1.0, box.center_mass)], Container("c", 0.3, 0.2, 0.1),
    ...                    os.path.join(tempfile.mkdtemp(), "steps.png"))
    >>> out.stat().st_size > 0
    True
    """
    bodies = list(bodies)
    colours = _colours(len(bodies))
    L, W = container.length, container.width
    count = max(1, len(bodies))
    cols = min(columns, count)
    rows = -(-count // cols)
    fig, axs = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.9 * rows + 0.4), squeeze=False, constrained_layout=True)
    pad = 0.04 * max(L, W)
    for k, ax in enumerate(axs.ravel()):
        if k >= len(bodies):
            ax.axis("off")
            continue
        shown = bodies[: k + 1]
        faded = [tuple(0.55 + 0.45 * np.asarray(c[:3])) if j < k else c for j, c in enumerate(colours[: k + 1])]
        _view(ax, shown, faded, (0, 1), 2, 1.0)
        _labels(ax, shown, (0, 1), 0.06 * max(L, W))
        ax.add_patch(Rectangle((0, 0), L, W, fill=False, ec="black", lw=1.2, zorder=20))
        ax.set_xlim(-pad, L + pad)
        ax.set_ylim(-pad, W + pad)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        caption = labels[k] if labels is not None else f"{k + 1}. place {bodies[k].id}"
        ax.set_title(caption, fontsize=9)
    fig.suptitle(title or f"step by step in {container.name} (from above; the newest item in full colour)")
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
