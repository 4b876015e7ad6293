"""The PatchTree: the paper's tree Υ (Section IV) as flat arrays, with save/load to one ``.npz``.

Node 0 is the root (the whole surface); its children are the monotone patches (stage 1); their
children are the facets of each patch's Platonic solid (stage 2) and below them the quadtrees of the
normal (stage 2) and torque (stage 3) subdivisions. Nodes are numbered level by level (breadth first)
in the order they were created; ``child_idx`` lists each node's children left to right, and ``rank``
is the postorder visit rank that defines the paper's ⪯ order (Section V-B).
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from patchtree_jax._io import atomic_output
from patchtree_jax.errors import PatchTreeError
from patchtree_jax.tree.monotone import MONOTONE_NAMES

STAGE_ROOT, STAGE_MONOTONE, STAGE_NORMAL, STAGE_TORQUE = 0, 1, 2, 3

UNSPLIT_NONE, UNSPLIT_SINGLE_VERTEX, UNSPLIT_NO_PROGRESS, UNSPLIT_REFINE_LIMIT = 0, 1, 2, 3
UNSPLIT_NAMES: tuple[str, ...] = ("none", "single_vertex", "no_progress", "refine_limit")

_ARRAY_FIELDS = (
    "parent",
    "child_ptr",
    "child_idx",
    "depth",
    "stage",
    "rank",
    "is_leaf",
    "monotone_type",
    "triangle",
    "rect",
    "mono_dirs_ptr",
    "mono_dirs",
    "region_ptr",
    "region_idx",
    "innermost_vertex",
    "leaf_of_vertex",
    "leaves",
    "gamma",
    "torque_variation",
    "torque_centroid",
    "torque_axes",
    "torque_low",
    "torque_high",
    "unsplittable",
)


@dataclass(frozen=True, eq=False)
class PatchTree:
    """Patch tree over N nodes of a mesh with n vertices (node 0 = root).

    Contract arrays (see the project's interface notes):
        parent: ``[N]`` int32, -1 for the root.
        child_ptr: ``[N+1]`` int32, child_idx: ``[C]`` int32; children of i are
            ``child_idx[child_ptr[i]:child_ptr[i+1]]``, left to right.
        depth: ``[N]`` int32 (root 0, monotone patches 1, facets 2, ...).
        stage: ``[N]`` int8: 0 root, 1 monotone patch, 2 normal-stage node (a facet of the solid or a
            Gauss-map 4-split child), 3 torque-stage node (a torque-PCA 4-split child).
        rank: ``[N]`` int32 postorder visit rank (the ⪯ order); is_leaf: ``[N]`` bool.
        monotone_type: ``[N]`` int8 type of the monotone ancestor (0 convex, 1 concave,
            2 developable, 3 saddle; -1 root).
        triangle: ``[N, 3, 3]`` unit vertices (CCW from outside) of the subtending spherical triangle
            T_N for stage-2 nodes, the nearest stage-2 ancestor's for stage-3 nodes, NaN otherwise.
        rect: ``[N, 4, 3]`` principal rectangle B_N, corners τ̄ ± δ1/2 u1 ± δ2/2 u2 (m) for stage-3
            nodes, NaN otherwise.
        mono_dirs_ptr: ``[N+1]`` int64, mono_dirs: ``[D, 3]`` unit vertices of the solid's facets hit by
            the normals of a stage-1 node (empty for other nodes).
        region_ptr: ``[N+1]`` int64, region_idx: ``[R]`` int32 mesh vertices of each node's region
            (vertices of its leaves, leaves in postorder, ascending within a leaf).
        innermost_vertex: ``[N]`` int32, for leaves the region vertex farthest (along mesh edges inside
            the region) from the region boundary (footnote 7); -1 for internal nodes.
        leaf_of_vertex: ``[n]`` int32 leaf node of each vertex, -1 where excluded (kappa_max or unused).
        leaves: ``[t]`` int32 leaf ids in postorder.
        params: the build parameters (delta_g, delta_tau, solid, kappa_max and the noise options).

    Extra arrays (diagnostics, used by the tests and the quick-rejection variants):
        gamma: ``[N]`` float64, total absolute Gaussian curvature Σ|Ω| (sr) of the node's mesh faces,
            except on developable patches where it is the area of T_N (II-A end); NaN for root/monotone.
        torque_variation: ``[N]`` sqrt(Σ δ_i²) (m) where the torque PCA was evaluated, NaN elsewhere.
        torque_centroid: ``[N, 3]`` τ̄ (m); torque_axes: ``[N, 3, 3]`` rows u1, u2, u3;
        torque_low, torque_high: ``[N, 3]`` min/max of (τ - τ̄)·u_i (m): the exact bounding box.
        unsplittable: ``[N]`` int8, why a leaf above a threshold was not split (UNSPLIT_NAMES), 0 else.
    """

    parent: np.ndarray
    child_ptr: np.ndarray
    child_idx: np.ndarray
    depth: np.ndarray
    stage: np.ndarray
    rank: np.ndarray
    is_leaf: np.ndarray
    monotone_type: np.ndarray
    triangle: np.ndarray
    rect: np.ndarray
    mono_dirs_ptr: np.ndarray
    mono_dirs: np.ndarray
    region_ptr: np.ndarray
    region_idx: np.ndarray
    innermost_vertex: np.ndarray
    leaf_of_vertex: np.ndarray
    leaves: np.ndarray
    gamma: np.ndarray
    torque_variation: np.ndarray
    torque_centroid: np.ndarray
    torque_axes: np.ndarray
    torque_low: np.ndarray
    torque_high: np.ndarray
    unsplittable: np.ndarray
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return int(self.parent.shape[0])

    @property
    def n_leaves(self) -> int:
        return int(self.leaves.shape[0])

    @property
    def height(self) -> int:
        """Largest node depth (the root has depth 0)."""
        return int(self.depth.max()) if self.depth.size else 0

    @property
    def n_vertices(self) -> int:
        return int(self.leaf_of_vertex.shape[0])

    def children(self, node: int) -> np.ndarray:
        """Children ``[c]`` of ``node``, left to right."""
        return self.child_idx[self.child_ptr[node] : self.child_ptr[node + 1]]

    def region(self, node: int) -> np.ndarray:
        """Mesh vertex ids ``[k]`` of the region of ``node``."""
        return self.region_idx[self.region_ptr[node] : self.region_ptr[node + 1]]

    def monotone_counts(self) -> dict[str, int]:
        """Number of monotone patches of each type: {"convex", "concave", "developable", "saddle"}."""
        types = self.monotone_type[self.stage == STAGE_MONOTONE]
        counts = np.bincount(types.astype(np.int64), minlength=4)
        return {name: int(counts[i]) for i, name in enumerate(MONOTONE_NAMES)}

    def unsplittable_counts(self) -> dict[str, int]:
        """Leaves above a threshold that could not be split, by reason (no_progress, single_vertex, ...)."""
        counts = np.bincount(self.unsplittable[self.is_leaf].astype(np.int64), minlength=len(UNSPLIT_NAMES))
        return {name: int(counts[i]) for i, name in enumerate(UNSPLIT_NAMES) if i > 0}

    def summary(self) -> dict[str, Any]:
        """Counts for reports: height, nodes, leaves, monotone types, leaf sizes, unsplittable leaves."""
        sizes = np.diff(self.region_ptr)[self.leaves]
        return {
            "n_vertices": self.n_vertices,
            "n_excluded": int(np.sum(self.leaf_of_vertex < 0)),
            "height": self.height,
            "n_leaves": self.n_leaves,
            "n_nodes": self.n_nodes,
            "monotone": self.monotone_counts(),
            "leaf_vertices": {
                "min": int(sizes.min()) if sizes.size else 0,
                "median": float(np.median(sizes)) if sizes.size else 0.0,
                "max": int(sizes.max()) if sizes.size else 0,
            },
            "leaves_by_stage": {
                "normal": int(np.sum(self.stage[self.leaves] == STAGE_NORMAL)),
                "torque": int(np.sum(self.stage[self.leaves] == STAGE_TORQUE)),
            },
            "unsplittable_leaves": self.unsplittable_counts(),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write every array and the parameters to one ``.npz`` (atomically)."""
        arrays = {name: getattr(self, name) for name in _ARRAY_FIELDS}
        arrays["params_json"] = np.array(json.dumps(self.params))
        with atomic_output(path) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PatchTree:
        """Read a tree written by :meth:`save`."""
        try:
            data = np.load(path, allow_pickle=False)
            if not hasattr(data, "files"):  # a plain .npy array, not an archive of arrays
                raise PatchTreeError(f"{path}: not a patch tree file (one array, not an .npz archive)")
            with data:
                missing = [name for name in _ARRAY_FIELDS if name not in data]
                if missing or "params_json" not in data:
                    raise PatchTreeError(f"{path}: not a patch tree file (missing {', '.join(missing)})")
                arrays = {name: data[name] for name in _ARRAY_FIELDS}
                try:
                    params = json.loads(str(data["params_json"]))
                except json.JSONDecodeError as error:
                    raise PatchTreeError(f"{path}: damaged patch tree file (params_json: {error})") from None
        except (OSError, EOFError, zipfile.BadZipFile, KeyError) as error:
            raise PatchTreeError(f"{path}: cannot read patch tree: {error}") from error
        except ValueError as error:  # np.load's guess at a text file mentions pickles; it is not one
            raise PatchTreeError(f"{path}: not a patch tree file (not an .npz archive of arrays)") from error
        _check_consistent(arrays, str(path))
        return cls(**arrays, params=params)


def _check_consistent(arrays: dict[str, np.ndarray], path: str) -> None:
    """Refuse a tree file whose arrays disagree on the node count or point outside it (a damaged file).
    ``arrays`` holds every field of ``_ARRAY_FIELDS`` (checked by the caller)."""
    n = len(arrays["parent"])
    wrong = [
        k
        for k in ("depth", "stage", "rank", "is_leaf", "monotone_type", "triangle", "rect")
        if len(arrays[k]) != n
    ]
    wrong += [k for k in ("child_ptr", "mono_dirs_ptr", "region_ptr") if len(arrays[k]) != n + 1]
    if wrong:
        raise PatchTreeError(f"{path}: damaged patch tree file ({', '.join(wrong)} disagree with {n} nodes)")
    for name, low in (("parent", -1), ("child_idx", 0), ("leaf_of_vertex", -1)):
        a = arrays[name]
        if a.size and (a.min() < low or a.max() >= n):
            raise PatchTreeError(f"{path}: damaged patch tree file ({name} outside the {n} nodes)")
    ptr = arrays["child_ptr"]
    if ptr[0] != 0 or ptr[-1] != len(arrays["child_idx"]) or np.any(np.diff(ptr) < 0):
        raise PatchTreeError(f"{path}: damaged patch tree file (child_ptr does not index child_idx)")


assert {f.name for f in fields(PatchTree)} == set(_ARRAY_FIELDS) | {"params"}
