"""Build the patch tree of a mesh (paper Sections II–IV), level by level, vectorised.

Pipeline (one stage per module): :mod:`~patchtree_jax.tree.monotone` decomposes the surface into
monotone patches (depth 1); each patch gets its own Platonic solid and its vertices are split by the
facet their normal hits (depth 2); then every node is subdivided, one whole tree level at a time:

**Normal stage (II-A).** A node's total Gaussian curvature γ is Σ|Ω(T_f)| over the mesh faces f assigned
to it, Ω(T_f) the Van Oosterom–Strackee solid angle of the triangle of f's three vertex normals (III).
The absolute value makes γ the area of the Gauss image counted with multiplicity, so saddle patches
(where the Gauss map reverses orientation and Ω < 0) are measured like the others. *Face rule:* a face
belongs to the region of its representative vertex, the (non-excluded) vertex whose normal is closest to
the face's mean normal, i.e. the face is a sample of the Gauss image at its centroid normal. The rule
does not depend on the level, so γ of a node is exactly the sum of its children's γ and Σγ over the
leaves is the total curvature of the mesh (4π on a closed convex surface, Gauss–Bonnet).
On developable patches (degenerate Gauss image: curves and points) γ is the area Ω(T_N) of the node's
spherical triangle instead, as the end of II-A prescribes ("their total area reflects variation of the
normal"). A node with γ ≥ delta_g splits T_N into four (:func:`patchtree_jax.sphere.split4`) and its
vertices by the child triangle their normal lies in. (γ ≥ delta_g is tested with a relative slack of
1e-9, so an icosahedron facet of area exactly π/5 splits under delta_g = π/5.)

*Path compression.* When all of a node's normals fall in one child triangle, no child is made: the node
takes that smaller triangle as its T_N and is tested again (the paper's single-child chain, collapsed;
T_N is then the smallest triangle of the 4-split hierarchy holding the normals, the tightest bound for the
quick rejection). After ``max_refine`` such steps (identical normals) the node is a leaf.

**Torque stage (II-B, III).** A node with γ < delta_g (and its torque-stage descendants) gets the PCA of its
torques τ = p × n̂ (:mod:`~patchtree_jax.tree.torque`); if sqrt(Σδ_i²) > delta_tau it is split at the
centroid τ̄ along u1 and u2 into four quadrants (children stored as stage 3 with their own principal
rectangle B_N = τ̄ ± δ1/2 u1 ± δ2/2 u2 and, for the mixed quick-rejection case, the triangle of their
nearest stage-2 ancestor).

**Connected pieces.** The vertices of a child triangle or quadrant need not be connected on the surface
(jagged Gauss-map boundaries, two sides of a handle with the same torques). Every split therefore cuts
each child into its connected pieces (mesh edges between vertices of the same child), which become
siblings with the same T_N or quadrant: every node's region is connected, so a finger can move inside it
(Section V-D) and the innermost vertex is meaningful. A detached fragment of fewer than
``min_region_vertices`` vertices (default 3: isolated vertices on a jagged boundary) that is not the
largest piece of its child is merged into the sibling piece with which it shares the most mesh edges
(:func:`~patchtree_jax.tree.graph.merge_small_components`); its normals then lie slightly outside that
sibling's triangle (its torques are inside the sibling's own PCA box, which is computed afterwards).
The largest piece of every child is kept, however small, so a split never undoes itself.
``min_region_vertices=1`` keeps every piece (T_N is then a strict bound of every region's normals).
Siblings are ordered by child slot (0..3 as in :func:`~patchtree_jax.sphere.split4`, or quadrant
(−,−), (+,−), (−,+), (+,+) in (u1, u2)), then by smallest vertex index.

**Unsplittable leaves.** A node above a threshold becomes a leaf anyway when it has a single vertex, when
its split (after merging small pieces) leaves one region with all its vertices ("no progress"), or when
path compression hits ``max_refine``. ``PatchTree.unsplittable`` records which; the tests check that such
leaves are rare.

**Leaves** get the innermost vertex: the region vertex farthest, along mesh edges inside the region, from
the region's boundary (vertices with a neighbour outside the region, or on an open mesh border); one
multi-source Dijkstra serves all leaves.

Cost: every level is O(n + f) array work (bincount group-bys, one sparse connected-components pass, one
batched eigh), and there are b = tree-height levels: O(n·b), as the paper states.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from patchtree_jax.errors import MeshError, ParameterError
from patchtree_jax.mesh.creases import CREASE_MARGIN_M, crease_vertices, near_creases
from patchtree_jax.mesh.object_mesh import mesh_fingerprint, mesh_label
from patchtree_jax.sphere import (
    N_FACETS,
    SOLIDS,
    facet_triangles,
    locate_in_facets,
    locate_in_split,
    split4,
    split_planes,
)
from patchtree_jax.sphere.solids import TIE_TOLERANCE, platonic_solid
from patchtree_jax.sphere.triangles import solid_angle, triangle_solid_angle
from patchtree_jax.tree.frame import solid_rotation
from patchtree_jax.tree.graph import boundary_distance, label_components, merge_small_components, mesh_edges
from patchtree_jax.tree.monotone import (
    DEVELOPABLE,
    curvature_class,
    excluded_vertices,
    monotone_patches,
)
from patchtree_jax.tree.patch_tree import (
    STAGE_MONOTONE,
    STAGE_NORMAL,
    STAGE_ROOT,
    STAGE_TORQUE,
    UNSPLIT_NO_PROGRESS,
    UNSPLIT_REFINE_LIMIT,
    UNSPLIT_SINGLE_VERTEX,
    PatchTree,
)
from patchtree_jax.tree.torque import grouped_pca, vertex_torques

log = logging.getLogger("patchtree_jax.tree")

_SPLIT_SLACK = 1e-9


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ParameterError(f"{name} must be a positive number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ParameterError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _validate(mesh: Any, delta_g: Any, delta_tau: Any, solid: Any, kappa_max: Any, options: dict) -> tuple:
    if not all(hasattr(mesh, name) for name in ("vertices", "faces", "vertex_normals", "rho", "n_vertices")):
        raise ParameterError(
            "build_tree takes an ObjectMesh (load_mesh, or ObjectMesh.from_arrays), "
            f"not a {type(mesh).__name__}"
        )
    delta_g = _positive("delta_g", delta_g)
    delta_tau = _positive("delta_tau", delta_tau)
    if solid not in SOLIDS:
        raise ParameterError(f"unknown solid {solid!r}: choose one of {', '.join(SOLIDS)}")
    if kappa_max is not None:
        if isinstance(kappa_max, bool) or not isinstance(kappa_max, int | float | np.integer | np.floating):
            raise ParameterError(f"kappa_max must be a number or None, got {kappa_max!r}")
        kappa_max = float(kappa_max)
        if not math.isfinite(kappa_max) or kappa_max >= 0.0:
            raise ParameterError(
                "kappa_max is the fingertip's largest principal curvature in the paper's convention and "
                f"must be negative (-1/r for a tip of radius r metres), got {kappa_max!r}"
            )
    if not (math.isfinite(options["zero_band"]) and options["zero_band"] >= 0.0):
        raise ParameterError(f"zero_band must be >= 0, got {options['zero_band']!r}")
    if not (0.0 <= options["min_patch_area"] < 1.0):
        raise ParameterError(f"min_patch_area must be in [0, 1), got {options['min_patch_area']!r}")
    if int(options["min_region_vertices"]) < 1:
        raise ParameterError(f"min_region_vertices must be >= 1, got {options['min_region_vertices']!r}")
    if options["torque_spread"] not in ("extent", "std"):
        raise ParameterError(f"torque_spread must be 'extent' or 'std', got {options['torque_spread']!r}")
    if int(options["max_refine"]) < 0:
        raise ParameterError(f"max_refine must be >= 0, got {options['max_refine']!r}")

    source = getattr(mesh, "source", None)
    try:
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces)
    except AttributeError as error:
        raise MeshError(f"not an ObjectMesh: {error}", source) from error
    if vertices.ndim != 2 or vertices.shape[1] != 3 or vertices.shape[0] == 0:
        raise MeshError(f"vertices must be [n, 3] with n > 0, got shape {vertices.shape}", source)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0:
        raise MeshError(
            f"mesh has no faces (faces shape {faces.shape}); a patch tree needs a surface", source
        )
    if not np.issubdtype(faces.dtype, np.integer) or faces.min() < 0 or faces.max() >= vertices.shape[0]:
        raise MeshError("faces must index the vertices", source)
    n = vertices.shape[0]
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
    gauss = np.asarray(mesh.gaussian_curvature, dtype=np.float64)
    mean = np.asarray(mesh.mean_curvature, dtype=np.float64)
    principal = np.asarray(mesh.principal_curvatures, dtype=np.float64)
    area = np.asarray(mesh.vertex_area, dtype=np.float64)
    for name, arr, shape in (
        ("vertex_normals", normals, (n, 3)),
        ("gaussian_curvature", gauss, (n,)),
        ("mean_curvature", mean, (n,)),
        ("principal_curvatures", principal, (n, 2)),
        ("vertex_area", area, (n,)),
    ):
        if arr.shape != shape:
            raise MeshError(f"{name} has shape {arr.shape}, expected {shape}", source)
    used = np.bincount(faces.ravel().astype(np.int64), minlength=n) > 0
    for name, arr in (
        ("vertices", vertices),
        ("vertex_normals", normals),
        ("gaussian_curvature", gauss),
        ("mean_curvature", mean),
        ("principal_curvatures", principal),
        ("vertex_area", area),
    ):
        bad = ~np.isfinite(arr[used])
        if np.any(bad):
            raise MeshError(
                f"{name} has {int(np.any(bad.reshape(bad.shape[0], -1), axis=1).sum())} "
                "non-finite entries on used vertices",
                source,
            )
    # A vertex whose faces all have (next to) no area has no surface around it: its normal and
    # curvature are noise, so it is left out like an unused one (no patch, no contact).
    if np.any(used):
        used &= area > 1e-9 * float(np.median(area[used]))
    norm = np.linalg.norm(normals, axis=1)
    if np.any(norm[used] < 1e-12):
        raise MeshError("some used vertices have zero normals", source)
    rho = float(mesh.rho)
    if not (math.isfinite(rho) and rho > 0.0):
        raise MeshError(f"radius of gyration rho must be positive, got {rho!r}", source)
    normals = normals / np.where(norm > 0, norm, 1.0)[:, None]
    boundary = getattr(mesh, "boundary_vertex", None)
    boundary = np.zeros(n, bool) if boundary is None else np.asarray(boundary, dtype=bool)
    return (
        delta_g,
        delta_tau,
        kappa_max,
        vertices,
        faces.astype(np.int64),
        normals,
        gauss,
        mean,
        principal,
        area,
        rho,
        used,
        boundary,
    )


class _Nodes:
    """Growable node attribute arrays (capacity doubling)."""

    def __init__(self, capacity: int):
        self.size = 0
        self.cap = max(capacity, 16)
        self.parent = np.full(self.cap, -1, np.int64)
        self.depth = np.zeros(self.cap, np.int64)
        self.stage = np.zeros(self.cap, np.int8)
        self.mtype = np.full(self.cap, -1, np.int8)
        self.tri = np.full((self.cap, 3, 3), np.nan)
        self.refine = np.zeros(self.cap, np.int64)
        self.unsplit = np.zeros(self.cap, np.int8)
        self.gamma_eval = np.full(self.cap, np.nan)

    def _grow(self, need: int) -> None:
        if need <= self.cap:
            return
        new = max(need, 2 * self.cap)
        for name in ("parent", "depth", "stage", "mtype", "tri", "refine", "unsplit", "gamma_eval"):
            old = getattr(self, name)
            fill = -1 if name in ("parent", "mtype") else (np.nan if old.dtype.kind == "f" else 0)
            arr = np.full((new, *old.shape[1:]), fill, dtype=old.dtype)
            arr[: self.cap] = old
            setattr(self, name, arr)
        self.cap = new

    def add(self, parent: np.ndarray, stage: int, tri: np.ndarray | None, mtype: np.ndarray) -> np.ndarray:
        k = parent.shape[0]
        self._grow(self.size + k)
        ids = np.arange(self.size, self.size + k)
        self.parent[ids] = parent
        self.depth[ids] = np.where(parent >= 0, self.depth[np.maximum(parent, 0)] + 1, 0)
        self.stage[ids] = stage
        self.mtype[ids] = mtype
        if tri is not None:
            self.tri[ids] = tri
        self.size += k
        return ids


def _split_children(
    nodes: _Nodes,
    edges: np.ndarray,
    vertex_node: np.ndarray,
    vsel: np.ndarray,
    slot: np.ndarray,
    n_slots: int,
    min_region_vertices: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cut the vertices ``vsel`` (with child slot ``slot``) of their nodes into connected pieces.

    Returns ``(piece [len(vsel)], piece_parent [k], piece_slot [k], n_pieces_per_parent)`` with pieces
    numbered by (parent, slot, smallest vertex).
    """
    n = vertex_node.shape[0]
    label = np.full(n, -1, np.int64)
    label[vsel] = vertex_node[vsel] * n_slots + slot
    comp = label_components(edges, label)
    if min_region_vertices > 1:
        group = np.where(label >= 0, label // n_slots, -1)
        comp, label = merge_small_components(
            edges,
            comp,
            group,
            np.where(label >= 0, label, 0),
            np.ones(n),
            float(min_region_vertices),
            protect_heaviest_per_key=True,
        )
    piece = comp[vsel]
    k = int(piece.max()) + 1
    first = np.full(k, -1, np.int64)
    first[piece] = vsel  # any member identifies the piece's parent and slot
    piece_label = label[first]
    return piece, piece_label // n_slots, piece_label % n_slots, np.bincount(piece_label // n_slots)


def build_tree(
    mesh: Any,
    *,
    delta_g: float,
    delta_tau: float,
    solid: str = "icosahedron",
    kappa_max: float | None = None,
    exclude_creases: bool = False,
    crease_margin: float = CREASE_MARGIN_M,
    zero_band: float = 0.05,
    min_patch_area: float = 0.002,
    min_region_vertices: int = 3,
    max_refine: int = 16,
    torque_spread: str = "extent",
    gauss_frame: str = "principal",
) -> PatchTree:
    """Build the patch tree Υ of ``mesh`` (paper Sections II–IV); see the module docstring for every rule.

    Args:
        mesh: an :class:`~patchtree_jax.mesh.ObjectMesh` (vertices in metres, COM frame, outward normals,
            Meyer curvatures in the paper's sign convention).
        delta_g: threshold δ_G on the total Gaussian curvature of a patch (sr), > 0.
        delta_tau: threshold δ_τ on the torque variation sqrt(Σδ_i²) (m, torque per unit force), > 0.
        solid: ``"tetrahedron"``, ``"octahedron"`` or ``"icosahedron"``.
        kappa_max: fingertip's largest principal curvature (1/m, < 0, footnote 3) or None.
        exclude_creases: also exclude the mesh's ``crease_vertex`` (sharp edges and corners, where the
            vertex normal is an average of faces far apart; :mod:`patchtree_jax.mesh.creases`) like the
            points kappa_max excludes: they belong to no patch, so no contact is placed there. The
            paper's tree (default False) keeps them; ``plan`` excludes them by default. A mesh without
            ``crease_vertex`` (assembled by hand) gets them from its faces' normals (the one-ring rule).
        crease_margin: m, with ``exclude_creases``: also exclude the vertices closer than this to a crease
            vertex (``CREASE_MARGIN_M``, a fingertip's contact patch; 0: the crease vertices alone). Where
            that would leave no vertex (an object whose faces are all narrower), the crease vertices
            alone are excluded, with a warning; ``params["crease_margin"]`` records the margin used.
        zero_band: K is zero where |K| ≤ zero_band·(H² + 1/ρ²) (footnote 4, scale-invariant).
        min_patch_area: monotone patches below this fraction of the area merge into a neighbour.
        min_region_vertices: split pieces with fewer vertices merge into a sibling.
        max_refine: limit of path-compression steps of one node (identical normals).
        gauss_frame: ``"principal"`` lays the solid along the surface's principal axes, turned by a
            fixed generic rotation (:mod:`patchtree_jax.tree.frame`), so that the tree turns with the
            object; ``"file"`` in the file's axes (the trees before the fourteenth session). Recorded
            with the rotation in ``params["gauss_rotation"]`` (columns: the solid's axes in the mesh
            frame).
        torque_spread: ``"extent"`` (δ_i = max - min along u_i, the project convention) or ``"std"``
            (δ_i = standard deviation along u_i), for comparison with the paper's leaf counts.

    Returns:
        the :class:`PatchTree`.

    Raises:
        ParameterError: a threshold not positive, an unknown solid, kappa_max not negative, bad options.
        MeshError: a mesh without faces, or with non-finite or mis-shaped geometry.
    """
    options = {
        "zero_band": float(zero_band),
        "min_patch_area": float(min_patch_area),
        "min_region_vertices": int(min_region_vertices),
        "max_refine": int(max_refine),
        "torque_spread": str(torque_spread),
    }
    (
        delta_g,
        delta_tau,
        kappa_max,
        vertices,
        faces,
        normals,
        gauss,
        mean,
        principal,
        area,
        rho,
        used,
        boundary,
    ) = _validate(mesh, delta_g, delta_tau, solid, kappa_max, options)
    n = vertices.shape[0]
    edges = mesh_edges(faces)
    if gauss_frame not in ("principal", "file"):
        raise ParameterError(f'gauss_frame must be "principal" or "file", got {gauss_frame!r}')
    rotation = solid_rotation(vertices[used], area[used]) if gauss_frame == "principal" else np.eye(3)
    if not isinstance(exclude_creases, bool | np.bool_):
        raise ParameterError(f"exclude_creases must be True or False, got {exclude_creases!r}")
    excluded = ~used | excluded_vertices(principal, kappa_max)
    if np.all(excluded):
        raise ParameterError(
            f"kappa_max={kappa_max} excludes every vertex: no point of the surface is flat enough for the "
            "fingertip (make kappa_max more negative, i.e. a smaller tip)"
        )
    if not (np.isfinite(crease_margin) and crease_margin >= 0):
        raise ParameterError(f"crease_margin must be a non-negative length in metres, got {crease_margin!r}")
    margin_used = 0.0
    if exclude_creases:
        creases = getattr(mesh, "crease_vertex", None)
        if creases is None:  # a mesh assembled by hand: the one-ring rule of ObjectMesh.from_arrays
            creases = crease_vertices(vertices, faces, normals)
        creases = np.asarray(creases, dtype=bool)
        near = near_creases(vertices, creases, float(crease_margin))
        margin_used = float(crease_margin)
        if crease_margin > 0 and np.all(excluded | near) and not np.all(excluded | creases):
            log.warning(
                "%s: no vertex is %g mm from every sharp edge; contacts are kept off the crease vertices "
                "only", mesh_label(mesh), 1e3 * crease_margin,
            )  # fmt: skip
            near, margin_used = creases, 0.0
        excluded = excluded | near
        if np.all(excluded):
            raise ParameterError(
                "every vertex lies on a sharp crease (a mesh this coarse has no face interiors: let "
                "load_mesh refine it, i.e. leave out --no-refine / refine=None, or keep the creases as "
                "contacts with --crease-contacts / exclude_creases=False)"
            )

    # --- monotone decomposition (depth 1)
    cls = curvature_class(gauss, mean, rho, zero_band)
    patch, patch_type = monotone_patches(edges, cls, area, excluded, min_patch_area)
    n_patches = patch_type.shape[0]

    # --- faces: representative vertex and |solid angle| of the normal triangle
    fn = normals[faces]  # [f, 3, 3]
    mean_normal = fn.sum(axis=1)
    closeness = np.einsum("fki,fi->fk", fn, mean_normal)
    closeness = np.where(excluded[faces], -np.inf, closeness)
    face_ok = np.isfinite(closeness.max(axis=1))
    face_rep = faces[np.arange(faces.shape[0]), np.argmax(closeness, axis=1)][face_ok]
    face_omega = np.abs(solid_angle(fn[:, 0], fn[:, 1], fn[:, 2]))[face_ok]

    torques = vertex_torques(vertices, normals)
    nodes = _Nodes(2 * n + 2 * n_patches + 16)
    nodes.add(np.array([-1]), STAGE_ROOT, None, np.array([-1]))
    nodes.add(np.zeros(n_patches, np.int64), STAGE_MONOTONE, None, patch_type)
    vertex_node = np.where(patch >= 0, patch + 1, -1).astype(np.int64)

    # --- facets of each patch's solid (depth 2)
    n_facets = N_FACETS[solid]
    facets = facet_triangles(solid) @ rotation.T  # the solid in the mesh frame
    solid_vertices, solid_faces = platonic_solid(solid)
    solid_vertices = solid_vertices @ rotation.T
    vsel = np.flatnonzero(vertex_node >= 0)
    mono_dirs_ptr = np.zeros(nodes.size, np.int64)
    mono_dirs = np.zeros((0, 3))
    frontier = np.zeros(0, np.int64)
    if vsel.size:
        facet = locate_in_facets(normals[vsel] @ rotation, solid)  # in the solid's own frame
        hit = np.unique(vertex_node[vsel] * n_facets + facet)
        hit_patch, hit_facet = hit // n_facets, hit % n_facets
        corner = np.unique(
            np.stack([np.repeat(hit_patch, 3), solid_faces[hit_facet].ravel()], axis=1), axis=0
        )  # (monotone node, solid vertex) sorted
        mono_dirs = solid_vertices[corner[:, 1]]
        counts = np.bincount(corner[:, 0], minlength=1 + n_patches)
        mono_dirs_ptr = np.concatenate([[0], np.cumsum(counts)])
        piece, piece_parent, piece_slot, _ = _split_children(
            nodes, edges, vertex_node, vsel, facet, n_facets, options["min_region_vertices"]
        )
        ids = nodes.add(piece_parent, STAGE_NORMAL, facets[piece_slot], nodes.mtype[piece_parent])
        vertex_node[vsel] = ids[piece]
        frontier = ids
    phase_torque = np.zeros(frontier.shape[0], bool)  # per frontier node: already in the torque stage
    # edges inside frontier nodes: the only ones later splits can use (a cut edge stays cut)
    e_node = vertex_node[edges[:, 0]]
    active = edges[(e_node == vertex_node[edges[:, 1]]) & (e_node >= 0)]

    pca_ids: list[np.ndarray] = []
    pca_parts: list[tuple] = []

    def evaluate_torque(node_ids: np.ndarray, vmask_nodes: np.ndarray):
        """PCA of the given nodes; returns (GroupPCA, dense group per vertex, vertex ids)."""
        lookup = np.full(nodes.size, -1, np.int64)
        lookup[node_ids] = np.arange(node_ids.shape[0])
        vs = np.flatnonzero(vmask_nodes[np.maximum(vertex_node, 0)] & (vertex_node >= 0))
        g = lookup[vertex_node[vs]]
        pca = grouped_pca(torques[vs], g, node_ids.shape[0])
        pca_ids.append(node_ids)
        pca_parts.append((pca.centroid, pca.axes, pca.low, pca.high, pca.variation(options["torque_spread"])))
        return pca, g, vs

    while frontier.size:
        size = nodes.size
        in_front = np.zeros(size, bool)
        in_front[frontier] = True
        vsel = np.flatnonzero((vertex_node >= 0) & in_front[np.maximum(vertex_node, 0)])
        nvert = np.bincount(vertex_node[vsel], minlength=size)
        gamma_faces = np.bincount(vertex_node[face_rep], weights=face_omega, minlength=size)

        normal_nodes = frontier[~phase_torque]
        is_dev = nodes.mtype[normal_nodes] == DEVELOPABLE
        gamma = np.where(is_dev, triangle_solid_angle(nodes.tri[normal_nodes]), gamma_faces[normal_nodes])
        nodes.gamma_eval[normal_nodes] = gamma
        above = gamma >= delta_g * (1.0 - _SPLIT_SLACK)
        split_n = normal_nodes[above & (nvert[normal_nodes] >= 2)]
        single = normal_nodes[above & (nvert[normal_nodes] < 2)]
        nodes.unsplit[single] = UNSPLIT_SINGLE_VERTEX
        torque_nodes = np.concatenate([frontier[phase_torque], normal_nodes[~above]])

        slot_t = np.zeros(0, np.int64)
        vs_t = np.zeros(0, np.int64)
        if torque_nodes.size:
            mask = np.zeros(size, bool)
            mask[torque_nodes] = True
            pca, g, vs = evaluate_torque(torque_nodes, mask)
            wants = pca.variation(options["torque_spread"]) > delta_tau
            can = nvert[torque_nodes] >= 2
            nodes.unsplit[torque_nodes[wants & ~can]] = UNSPLIT_SINGLE_VERTEX
            vmask = (wants & can)[g]
            vs_t = vs[vmask]
            x = pca.coords[vmask]
            # a vertex on a quadrant's edge (within TIE_TOLERANCE of the group's torque variation) goes to the
            # + side: along a degenerate axis (collinear torques) all coordinates are rounding noise
            tie = (TIE_TOLERANCE * np.linalg.norm(pca.extent, axis=1))[g[vmask]]
            slot_t = (x[:, 0] >= -tie).astype(np.int64) + 2 * (x[:, 1] >= -tie).astype(np.int64)

        # normal split: slot of each vertex in the 4-split of its node's triangle
        vs_n = np.zeros(0, np.int64)
        slot_n = np.zeros(0, np.int64)
        compressed = np.zeros(0, np.int64)
        if split_n.size:
            mask = np.zeros(size, bool)
            mask[split_n] = True
            vs_n = vsel[mask[vertex_node[vsel]]]
            lookup = np.full(size, -1, np.int64)
            lookup[split_n] = np.arange(split_n.size)
            planes = split_planes(nodes.tri[split_n])
            slot_n = locate_in_split(normals[vs_n], planes=planes[lookup[vertex_node[vs_n]]])
            used_slots = np.zeros((size, 4), bool)
            used_slots[vertex_node[vs_n], slot_n] = True
            one_slot = used_slots[split_n].sum(axis=1) == 1
            compressed = split_n[one_slot]
            if compressed.size:
                slot_c = np.argmax(used_slots[compressed], axis=1)
                nodes.tri[compressed] = split4(nodes.tri[compressed])[np.arange(compressed.size), slot_c]
                nodes.refine[compressed] += 1
                limit = nodes.refine[compressed] > options["max_refine"]
                nodes.unsplit[compressed[limit]] = UNSPLIT_REFINE_LIMIT
                compressed = compressed[~limit]
                keep = ~np.isin(vertex_node[vs_n], split_n[one_slot])
                vs_n, slot_n = vs_n[keep], slot_n[keep]
            split_n = split_n[~one_slot]

        new_frontier = [compressed]
        new_phase = [np.zeros(compressed.size, bool)]
        for stage, vs_s, slot_s in ((STAGE_NORMAL, vs_n, slot_n), (STAGE_TORQUE, vs_t, slot_t)):
            if vs_s.size == 0:
                continue
            piece, piece_parent, piece_slot, per_parent = _split_children(
                nodes, active, vertex_node, vs_s, slot_s, 4, options["min_region_vertices"]
            )
            stuck = np.flatnonzero(per_parent == 1)
            if stuck.size:
                nodes.unsplit[stuck] = UNSPLIT_NO_PROGRESS
            good = per_parent[piece_parent] > 1
            remap = np.full(piece_parent.shape[0], -1, np.int64)
            remap[good] = np.arange(int(good.sum()))
            piece_parent, piece_slot = piece_parent[good], piece_slot[good]
            if stage == STAGE_NORMAL:
                tri = split4(nodes.tri[piece_parent])[np.arange(piece_parent.size), piece_slot]
            else:
                tri = nodes.tri[piece_parent]
            ids = nodes.add(piece_parent, stage, tri, nodes.mtype[piece_parent])
            moved = remap[piece] >= 0
            vertex_node[vs_s[moved]] = ids[remap[piece[moved]]]
            new_frontier.append(ids)
            new_phase.append(np.full(ids.size, stage == STAGE_TORQUE))
        frontier = np.concatenate(new_frontier)
        phase_torque = np.concatenate(new_phase)
        in_next = np.zeros(nodes.size, bool)
        in_next[frontier] = True
        e_node = vertex_node[active[:, 0]]
        active = active[(e_node == vertex_node[active[:, 1]]) & in_next[e_node]]

    return _assemble(
        nodes,
        vertices,
        edges,
        faces,
        face_rep,
        face_omega,
        torques,
        vertex_node,
        boundary,
        mono_dirs_ptr,
        mono_dirs,
        pca_ids,
        pca_parts,
        params={
            "delta_g": delta_g,
            "delta_tau": delta_tau,
            "solid": solid,
            "kappa_max": kappa_max,
            "exclude_creases": bool(exclude_creases),
            "crease_margin": margin_used,
            "gauss_frame": gauss_frame,
            "gauss_rotation": rotation.tolist(),
            "mesh_fingerprint": mesh_fingerprint(mesh),
            **options,
        },
    )


def _postorder_rank(parent: np.ndarray, depth: np.ndarray, child_ptr: np.ndarray, child_idx: np.ndarray):
    """Postorder ranks ``[N]`` and subtree sizes ``[N]``, vectorised level by level.

    rank(v) = base(v) + size(v) - 1 with base(child) = base(parent) + Σ sizes of its earlier siblings.
    """
    n_nodes = parent.shape[0]
    size = np.ones(n_nodes, np.int64)
    for d in range(int(depth.max()), 0, -1):
        at = np.flatnonzero(depth == d)
        np.add.at(size, parent[at], size[at])
    # exclusive prefix sums of sibling sizes along child_idx (children listed left to right)
    s = size[child_idx]
    csum = np.concatenate([[0], np.cumsum(s)])
    owner = np.repeat(np.arange(n_nodes), np.diff(child_ptr))
    offset = np.empty(n_nodes, np.int64)
    offset[0] = 0
    offset[child_idx] = csum[:-1] - csum[child_ptr[owner]]
    base = np.zeros(n_nodes, np.int64)
    for d in range(1, int(depth.max()) + 1):
        at = np.flatnonzero(depth == d)
        base[at] = base[parent[at]] + offset[at]
    return base + size - 1, size


def _assemble(
    nodes: _Nodes,
    vertices: np.ndarray,
    edges: np.ndarray,
    faces: np.ndarray,
    face_rep: np.ndarray,
    face_omega: np.ndarray,
    torques: np.ndarray,
    vertex_node: np.ndarray,
    boundary: np.ndarray,
    mono_dirs_ptr: np.ndarray,
    mono_dirs: np.ndarray,
    pca_ids: list[np.ndarray],
    pca_parts: list[tuple],
    params: dict,
) -> PatchTree:
    n_nodes = nodes.size
    parent = nodes.parent[:n_nodes]
    depth = nodes.depth[:n_nodes]
    stage = nodes.stage[:n_nodes]
    mtype = nodes.mtype[:n_nodes]

    order = np.argsort(parent[1:], kind="stable") + 1
    child_counts = np.bincount(parent[1:], minlength=n_nodes)
    child_ptr = np.concatenate([[0], np.cumsum(child_counts)])
    child_idx = order
    is_leaf = child_counts == 0
    rank, size = _postorder_rank(parent, depth, child_ptr, child_idx)
    leaves = np.flatnonzero(is_leaf)
    leaves = leaves[np.argsort(rank[leaves], kind="stable")]
    # a monotone patch without vertices cannot exist; a root without patches (all excluded) is a leaf
    leaf_of_vertex = vertex_node.copy()

    # regions: vertices sorted by (leaf rank, index) make every subtree a contiguous range
    valid = np.flatnonzero(leaf_of_vertex >= 0)
    vorder = valid[np.lexsort((valid, rank[leaf_of_vertex[valid]]))]
    leaf_count = np.bincount(leaf_of_vertex[valid], minlength=n_nodes)
    lo = np.full(n_nodes, np.iinfo(np.int64).max, np.int64)
    hi = np.zeros(n_nodes, np.int64)
    start = np.concatenate([[0], np.cumsum(leaf_count[leaves])])
    lo[leaves] = start[:-1]
    hi[leaves] = start[1:]
    for d in range(int(depth.max()), 0, -1):
        at = np.flatnonzero(depth == d)
        np.minimum.at(lo, parent[at], lo[at])
        np.maximum.at(hi, parent[at], hi[at])
    lo = np.minimum(lo, hi)
    region_count = hi - lo
    region_ptr = np.concatenate([[0], np.cumsum(region_count)]).astype(np.int64)
    total = int(region_ptr[-1])
    region_idx = vorder[np.repeat(lo - region_ptr[:-1], region_count) + np.arange(total)].astype(np.int32)

    # gamma: faces by representative vertex, summed up the tree; developable normal/torque nodes: Ω(T_N)
    gamma = np.bincount(leaf_of_vertex[face_rep], weights=face_omega, minlength=n_nodes)
    for d in range(int(depth.max()), 0, -1):
        at = np.flatnonzero(depth == d)
        np.add.at(gamma, parent[at], gamma[at])
    tri = nodes.tri[:n_nodes].copy()
    dev = (mtype == DEVELOPABLE) & (stage >= STAGE_NORMAL)
    gamma[dev] = triangle_solid_angle(tri[dev])

    # torque PCA results (+ leaves that were never evaluated: normal-stage unsplittable leaves)
    t_cent = np.full((n_nodes, 3), np.nan)
    t_axes = np.full((n_nodes, 3, 3), np.nan)
    t_low = np.full((n_nodes, 3), np.nan)
    t_high = np.full((n_nodes, 3), np.nan)
    t_var = np.full(n_nodes, np.nan)
    for ids, (c, a, lo_, hi_, var) in zip(pca_ids, pca_parts, strict=True):
        t_cent[ids], t_axes[ids], t_low[ids], t_high[ids], t_var[ids] = c, a, lo_, hi_, var
    missing = leaves[np.isnan(t_cent[leaves, 0]) & (stage[leaves] >= STAGE_NORMAL)]
    if missing.size:
        lookup = np.full(n_nodes, -1, np.int64)
        lookup[missing] = np.arange(missing.size)
        vs = valid[lookup[leaf_of_vertex[valid]] >= 0]
        pca = grouped_pca(torques[vs], lookup[leaf_of_vertex[vs]], missing.size)
        t_cent[missing], t_axes[missing], t_low[missing], t_high[missing] = (
            pca.centroid,
            pca.axes,
            pca.low,
            pca.high,
        )
        t_var[missing] = pca.variation(params["torque_spread"])
    rect = np.full((n_nodes, 4, 3), np.nan)
    st3 = np.flatnonzero(stage == STAGE_TORQUE)
    if st3.size:
        d = t_high[st3] - t_low[st3]
        u1 = t_axes[st3, 0] * (d[:, 0:1] / 2)
        u2 = t_axes[st3, 1] * (d[:, 1:2] / 2)
        c = t_cent[st3]
        rect[st3] = np.stack([c - u1 - u2, c + u1 - u2, c + u1 + u2, c - u1 + u2], axis=1)

    # innermost vertex of every leaf (footnote 7)
    innermost = np.full(n_nodes, -1, np.int64)
    if valid.size:
        dist = boundary_distance(vertices, edges, leaf_of_vertex, boundary)[valid]
        lv = leaf_of_vertex[valid]
        centroid = (
            np.stack(
                [np.bincount(lv, weights=vertices[valid, j], minlength=n_nodes) for j in range(3)], axis=1
            )
            / np.maximum(leaf_count, 1)[:, None]
        )
        closed = ~np.isfinite(dist)
        to_centroid = np.linalg.norm(vertices[valid] - centroid[lv], axis=1)
        score = np.where(closed, -to_centroid, dist)
        # Scores within TIE_TOLERANCE of the leaf's best are ties (a symmetric grid has exact ones, and
        # rounding must not decide them: it moves with the mesh's translation): the vertex nearest the
        # leaf's centroid wins, within the same tolerance, then the lowest index.
        scale = max(float(np.abs(score).max(initial=0.0)), float(to_centroid.max(initial=0.0)), 1e-300)
        best = np.full(n_nodes, -np.inf)
        np.maximum.at(best, lv, score)
        near_best = score >= best[lv] - TIE_TOLERANCE * scale
        centre = np.where(near_best, to_centroid, np.inf)
        closest = np.full(n_nodes, np.inf)
        np.minimum.at(closest, lv, centre)
        chosen = near_best & (to_centroid <= closest[lv] + TIE_TOLERANCE * scale)
        pick = np.lexsort((valid, ~chosen, lv))
        head = np.ones(pick.size, bool)
        head[1:] = lv[pick][1:] != lv[pick][:-1]
        innermost[lv[pick][head]] = valid[pick][head]

    if mono_dirs_ptr.shape[0] < n_nodes + 1:
        mono_dirs_ptr = np.concatenate(
            [mono_dirs_ptr, np.full(n_nodes + 1 - mono_dirs_ptr.shape[0], mono_dirs_ptr[-1])]
        )
    unsplit = nodes.unsplit[:n_nodes].copy()
    unsplit[~is_leaf] = 0
    return PatchTree(
        parent=parent.astype(np.int32),
        child_ptr=child_ptr.astype(np.int32),
        child_idx=child_idx.astype(np.int32),
        depth=depth.astype(np.int32),
        stage=stage.astype(np.int8),
        rank=rank.astype(np.int32),
        is_leaf=is_leaf,
        monotone_type=mtype.astype(np.int8),
        triangle=np.where((stage >= STAGE_NORMAL)[:, None, None], tri, np.nan),
        rect=rect,
        mono_dirs_ptr=mono_dirs_ptr.astype(np.int64),
        mono_dirs=np.asarray(mono_dirs, dtype=np.float64).reshape(-1, 3),
        region_ptr=region_ptr,
        region_idx=region_idx,
        innermost_vertex=innermost.astype(np.int32),
        leaf_of_vertex=leaf_of_vertex.astype(np.int32),
        leaves=leaves.astype(np.int32),
        gamma=gamma,
        torque_variation=np.where(stage >= STAGE_NORMAL, t_var, np.nan),
        torque_centroid=t_cent,
        torque_axes=t_axes,
        torque_low=t_low,
        torque_high=t_high,
        unsplittable=unsplit,
        params=params,
    )
