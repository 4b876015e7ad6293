"""Pictures of a patch tree: the mesh coloured by e-patch and by monotone type (PNG), and a GLB export.

Face colours: a face takes the leaf (or monotone type) of the majority of its vertices (of its first
vertex when all three differ); faces on excluded vertices (kappa_max) are grey. Leaf colours are hues
spaced by the golden angle over the leaves in a fixed pseudo-random order, so neighbouring e-patches get
visibly different colours and the same tree always gets the same picture.
"""

from __future__ import annotations

import colorsys
import os
from typing import Any

import numpy as np

from patchtree_jax._io import atomic_output

MONOTONE_COLORS = np.array(
    [
        [0.84, 0.26, 0.22, 1.0],  # convex: red
        [0.22, 0.42, 0.80, 1.0],  # concave: blue
        [0.30, 0.68, 0.33, 1.0],  # developable: green
        [0.95, 0.65, 0.15, 1.0],  # saddle: orange
    ]
)
EXCLUDED_COLOR = np.array([0.6, 0.6, 0.6, 1.0])


def face_labels(faces: np.ndarray, vertex_label: np.ndarray) -> np.ndarray:
    """Label ``[f]`` of each face: the label held by at least two of its vertices, else its first vertex's."""
    lab = np.asarray(vertex_label)[np.asarray(faces)]
    out = lab[:, 0].copy()
    two = lab[:, 1] == lab[:, 2]
    out[two] = lab[two, 1]
    return out


def leaf_palette(n_leaves: int, seed: int = 0) -> np.ndarray:
    """``[t, 4]`` RGBA colours, golden-angle hues with alternating lightness, in a fixed shuffled order."""
    golden = 0.618033988749895
    k = np.arange(n_leaves)
    hue = (k * golden) % 1.0
    light = np.where(k % 3 == 0, 0.45, np.where(k % 3 == 1, 0.62, 0.53))
    sat = np.where(k % 2 == 0, 0.75, 0.55)
    rgb = np.array([colorsys.hls_to_rgb(h, lt, s) for h, lt, s in zip(hue, light, sat, strict=True)])
    rgb = rgb.reshape(-1, 3)
    order = np.random.default_rng(seed).permutation(n_leaves)
    return np.concatenate([rgb[order], np.ones((n_leaves, 1))], axis=1)


def patch_face_colors(tree: Any, faces: np.ndarray) -> np.ndarray:
    """``[f, 4]`` RGBA colours of the faces by e-patch (leaf)."""
    leaf_index = np.full(tree.n_nodes, -1, np.int64)
    leaf_index[tree.leaves] = np.arange(tree.n_leaves)
    vertex_leaf = np.where(tree.leaf_of_vertex >= 0, leaf_index[np.maximum(tree.leaf_of_vertex, 0)], -1)
    lab = face_labels(faces, vertex_leaf)
    palette = leaf_palette(tree.n_leaves)
    return np.where((lab >= 0)[:, None], palette[np.maximum(lab, 0)], EXCLUDED_COLOR)


def monotone_face_colors(tree: Any, faces: np.ndarray) -> np.ndarray:
    """``[f, 4]`` RGBA colours of the faces by monotone type (convex, concave, developable, saddle)."""
    vt = np.where(tree.leaf_of_vertex >= 0, tree.monotone_type[np.maximum(tree.leaf_of_vertex, 0)], -1)
    lab = face_labels(faces, vt)
    return np.where((lab >= 0)[:, None], MONOTONE_COLORS[np.maximum(lab, 0)], EXCLUDED_COLOR)


def plot_patch_tree(mesh: Any, tree: Any, path: str | os.PathLike[str]) -> None:
    """PNG with two panels: the e-patches (leaves) and the monotone patches, coloured by type."""
    from patchtree_jax.viz.mesh_plot import render_mesh

    counts = tree.monotone_counts()
    short = {"convex": "convex", "concave": "concave", "developable": "dev.", "saddle": "saddle"}
    type_text = ", ".join(f"{v} {short[k]}" for k, v in counts.items() if v)
    render_mesh(
        mesh.vertices,
        mesh.faces,
        [patch_face_colors(tree, mesh.faces), monotone_face_colors(tree, mesh.faces)],
        [
            f"{tree.n_leaves} e-patches, height {tree.height}",
            f"monotone: {type_text}\nred convex, blue concave, green dev., orange saddle",
        ],
        path,
    )


def export_glb(mesh: Any, tree: Any, path: str | os.PathLike[str], *, by: str = "patch") -> None:
    """Write the mesh coloured by e-patch (``by="patch"``) or monotone type (``"monotone"``) as binary glTF.

    Faces are unshared (three vertices each) so every face keeps its own flat colour in any viewer.
    """
    import trimesh

    colors = patch_face_colors(tree, mesh.faces) if by == "patch" else monotone_face_colors(tree, mesh.faces)
    f = np.asarray(mesh.faces)
    vertices = np.asarray(mesh.vertices)[f].reshape(-1, 3)
    faces = np.arange(vertices.shape[0]).reshape(-1, 3)
    rgba = np.repeat((np.clip(colors, 0, 1) * 255).astype(np.uint8), 3, axis=0)
    out = trimesh.Trimesh(vertices=vertices, faces=faces, vertex_colors=rgba, process=False)
    data = out.export(file_type="glb")
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)
