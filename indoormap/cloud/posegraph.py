"""Keyframes, loop-closure candidates, the pose graph and the closing error.

The pose graph (Open3D's ``PoseGraph`` and ``global_optimization``, Levenberg-Marquardt) has one
node per registered frame, its pose camera-to-reference; one certain edge per chained pair and
one uncertain edge per loop closure, each weighted by the information matrix of its relative pose
(the inverse of the pose covariance from the weighted least squares or ICP, as the conclusion of
Khoshelham et al. proposes: "covariance matrices for pose vectors can be used to weight pose
vectors in the global adjustment"). Uncertain edges go through Open3D's line process, which
prunes a wrong loop closure (``edge_prune_threshold``).

Open3D's edge ``(source, target, T)`` maps the source node's frame into the target's; our pair
``T_ij`` maps frame j into frame i, so it becomes the edge ``(j, i, T_ij)``. Both the Open3D
information matrices and our covariances order the pose vector rotation first.

Frames joined by no chain of edges (a break that no loop closure bridged) form separate
components; each is optimised on its own with its first frame fixed.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..config import PoseGraphConfig
from . import se3

log = logging.getLogger(__name__)

_MIN_SIGMA = (1e-4, 1e-4)  # rad, m: the information of an edge is capped at 1/sigma^2 of these


@dataclass
class Edge:
    """A relative pose between nodes: ``T`` = T_ij (j into i), its covariance ``cov`` (6x6,
    rotation first) and whether it is a loop closure (``uncertain``)."""

    i: int
    j: int
    T: np.ndarray
    cov: np.ndarray | None
    uncertain: bool = False


def information(cov: np.ndarray | None) -> np.ndarray:
    """The 6x6 information matrix of a covariance (regularised: no direction more certain than
    0.1 mrad / 0.1 mm); identity-like when ``cov`` is None or singular."""
    floor = np.diag([_MIN_SIGMA[0] ** 2] * 3 + [_MIN_SIGMA[1] ** 2] * 3)
    if cov is None or not np.all(np.isfinite(cov)):
        return np.linalg.inv(np.diag([1e-4] * 3 + [1e-4] * 3))
    c = 0.5 * (cov + cov.T) + floor
    try:
        return np.linalg.inv(c)
    except np.linalg.LinAlgError:
        return np.linalg.inv(floor * 1e4)


def moved(T_a: np.ndarray, T_b: np.ndarray, cfg: PoseGraphConfig) -> bool:
    """Whether pose ``T_b`` is far enough from keyframe ``T_a`` for a new keyframe."""
    d, ang = se3.pose_error(T_a, T_b)
    return d >= cfg.keyframe_distance_m or np.degrees(ang) >= cfg.keyframe_angle_deg


def loop_candidates(pose: np.ndarray, index: int, keyframes: list[tuple[int, np.ndarray]],
                    cfg: PoseGraphConfig) -> list[int]:
    """Earlier keyframes (``(frame index, pose)``) to try a loop closure with: at least
    ``loop_min_separation`` frames back, within ``loop_radius_m`` and with viewing directions
    within ``loop_angle_deg``; the nearest ``loop_max_candidates`` first."""
    out = []
    axis = pose[:3, 2]
    for k, P in keyframes:
        if index - k < cfg.loop_min_separation:
            continue
        d = float(np.linalg.norm(P[:3, 3] - pose[:3, 3]))
        cosang = float(np.clip(np.dot(P[:3, 2], axis), -1.0, 1.0))
        if d <= cfg.loop_radius_m and np.degrees(np.arccos(cosang)) <= cfg.loop_angle_deg:
            out.append((d, k))
    return [k for _, k in sorted(out)[: cfg.loop_max_candidates]]


def components(n: int, edges: list[Edge]) -> np.ndarray:
    """Component label of each of ``n`` nodes under ``edges``."""
    if not edges:
        return np.arange(n)
    rows = np.array([e.i for e in edges])
    cols = np.array([e.j for e in edges])
    g = coo_matrix((np.ones(len(edges)), (rows, cols)), shape=(n, n))
    return connected_components(g, directed=False)[1]


def optimize(poses: np.ndarray, edges: list[Edge], cfg: PoseGraphConfig,
             max_correspondence_distance: float = 0.05) -> tuple[np.ndarray, dict]:
    """Optimise the node ``poses`` (n, 4, 4; camera-to-component-reference) over ``edges``.

    Returns the new poses and figures: ``loop_edges``, ``loop_edges_kept`` (uncertain edges the
    line process kept) and ``components``. Nodes of one component keep the frame of that
    component's first node."""
    import open3d as o3d  # noqa: PLC0415

    reg = o3d.pipelines.registration
    n = len(poses)
    labels = components(n, edges)
    out = poses.copy()
    kept = 0
    for comp in np.unique(labels):
        nodes = np.flatnonzero(labels == comp)
        comp_edges = [e for e in edges if labels[e.i] == comp]
        if not any(e.uncertain for e in comp_edges):
            continue  # a chain alone: nothing to adjust
        local = {int(k): m for m, k in enumerate(nodes)}
        ref = out[nodes[0]]
        inv_ref = se3.invert(ref)
        pg = reg.PoseGraph()
        for k in nodes:
            pg.nodes.append(reg.PoseGraphNode(inv_ref @ out[k]))
        for e in comp_edges:
            pg.edges.append(reg.PoseGraphEdge(local[e.j], local[e.i], e.T, information(e.cov),
                                              uncertain=e.uncertain))
        option = reg.GlobalOptimizationOption(
            max_correspondence_distance=max_correspondence_distance,
            edge_prune_threshold=cfg.edge_prune_threshold,
            preference_loop_closure=cfg.preference_loop_closure, reference_node=0)
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            reg.global_optimization(pg, reg.GlobalOptimizationLevenbergMarquardt(),
                                    reg.GlobalOptimizationConvergenceCriteria(), option)
        for m, k in enumerate(nodes):
            out[k] = ref @ np.asarray(pg.nodes[m].pose)
        kept += sum(1 for e in pg.edges if e.uncertain and e.confidence > 0.5)
    figures = {"loop_edges": sum(1 for e in edges if e.uncertain), "loop_edges_kept": kept,
               "components": int(len(np.unique(labels)))}
    return out, figures


def closing_error(T_first_last: np.ndarray, T_measured: np.ndarray | None = None):
    """Closing distance (m) and angle (rad) of an end-to-start chain: the transform from the
    last frame into the first (``T_first_last``) compared with the identity (a loop that ends
    exactly where it started, the paper's definition) or with a direct registration
    ``T_measured`` of the last frame to the first."""
    ref = np.eye(4) if T_measured is None else T_measured
    return se3.pose_error(ref, T_first_last)
