"""2D pose-graph optimisation (Gauss-Newton / Levenberg-Marquardt on SE(2), scipy.sparse).

Nodes are poses (x, y, yaw); an edge (i, j) measures ``Z_ij ≈ X_i⁻¹ X_j`` with a 3×3
information matrix. The error and its Jacobians follow Grisetti et al. 2010 ("A tutorial on
graph-based SLAM", eq. 30–33); loop edges get a Cauchy kernel so a wrong closure cannot drag the
graph far. The first node is held fixed (gauge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

__all__ = ["Edge", "compose_pose", "optimise_pose_graph", "relative_pose"]

F64 = NDArray[np.float64]


def _wrap(a: F64 | float) -> F64:
    return np.mod(np.asarray(a) + math.pi, 2 * math.pi) - math.pi


def relative_pose(a: F64, b: F64) -> F64:
    """``a⁻¹ ∘ b`` for (x, y, yaw) poses (broadcasts over leading axes)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, _wrap(b[..., 2] - a[..., 2])], axis=-1)


def compose_pose(a: F64, b: F64) -> F64:
    """``a ∘ b`` for (x, y, yaw) poses (broadcasts over leading axes)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            a[..., 0] + c * b[..., 0] - s * b[..., 1],
            a[..., 1] + s * b[..., 0] + c * b[..., 1],
            _wrap(a[..., 2] + b[..., 2]),
        ],
        axis=-1,
    )


@dataclass(frozen=True)
class Edge:
    """Measurement ``Z_ij = X_i⁻¹ X_j`` with information ``info`` (3×3); ``robust`` → Cauchy."""

    i: int
    j: int
    measurement: F64  # (3,)
    info: F64  # (3, 3)
    robust: bool = False


def optimise_pose_graph(
    poses: F64,
    edges: list[Edge],
    *,
    iterations: int = 30,
    cauchy: float = 1.0,
    tolerance: float = 1e-8,
) -> F64:
    """Optimised (N, 3) poses; node 0 fixed. Levenberg-Marquardt with a sparse normal matrix."""
    x = np.asarray(poses, np.float64).copy()
    n = len(x)
    if n < 2 or not edges:
        return x
    EI = np.array([e.i for e in edges])
    EJ = np.array([e.j for e in edges])
    Z = np.array([e.measurement for e in edges])
    OM = np.array([e.info for e in edges])
    robust = np.array([e.robust for e in edges])
    lam = 1e-4

    def errors(x: F64) -> F64:
        rel = relative_pose(x[EI], x[EJ])
        return relative_pose(Z, rel)

    def cost(err: F64) -> tuple[float, F64]:
        chi2 = np.einsum("ei,eij,ej->e", err, OM, err)
        w = np.where(robust, 1.0 / (1.0 + chi2 / cauchy**2), 1.0)
        rho = np.where(robust, cauchy**2 * np.log1p(chi2 / cauchy**2), chi2)
        return float(rho.sum()), w

    err = errors(x)
    total, w = cost(err)
    for _ in range(iterations):
        ci, si = np.cos(x[EI, 2]), np.sin(x[EI, 2])
        cz, sz = np.cos(Z[:, 2]), np.sin(Z[:, 2])
        dt = x[EJ, :2] - x[EI, :2]
        m = len(edges)
        # Rz^T Ri^T and its derivative with respect to theta_i
        RiT = np.stack([np.stack([ci, si], -1), np.stack([-si, ci], -1)], -2)
        dRiT = np.stack([np.stack([-si, ci], -1), np.stack([-ci, -si], -1)], -2)
        RzT = np.stack([np.stack([cz, sz], -1), np.stack([-sz, cz], -1)], -2)
        A = np.zeros((m, 3, 3))
        B = np.zeros((m, 3, 3))
        RR = RzT @ RiT
        A[:, :2, :2] = -RR
        A[:, :2, 2] = np.einsum("eab,ebc,ec->ea", RzT, dRiT, dt)
        A[:, 2, 2] = -1.0
        B[:, :2, :2] = RR
        B[:, 2, 2] = 1.0
        Om = OM * w[:, None, None]
        H_ii = np.einsum("eki,ekl,elj->eij", A, Om, A)
        H_ij = np.einsum("eki,ekl,elj->eij", A, Om, B)
        H_jj = np.einsum("eki,ekl,elj->eij", B, Om, B)
        b_i = np.einsum("eki,ekl,el->ei", A, Om, err)
        b_j = np.einsum("eki,ekl,el->ei", B, Om, err)
        r3 = np.arange(3)
        rows, cols, vals = [], [], []
        for a_idx, b_idx, blk in (
            (EI, EI, H_ii),
            (EI, EJ, H_ij),
            (EJ, EI, np.swapaxes(H_ij, 1, 2)),
            (EJ, EJ, H_jj),
        ):
            rr = (3 * a_idx[:, None, None] + r3[None, :, None]) + 0 * r3[None, None, :]
            cc = (3 * b_idx[:, None, None] + r3[None, None, :]) + 0 * r3[None, :, None]
            rows.append(rr.ravel())
            cols.append(cc.ravel())
            vals.append(blk.ravel())
        H = sp.coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(3 * n, 3 * n),
        ).tocsr()
        b = np.zeros(3 * n)
        np.add.at(b, (3 * EI[:, None] + r3).ravel(), b_i.ravel())
        np.add.at(b, (3 * EJ[:, None] + r3).ravel(), b_j.ravel())
        H = H[3:, 3:]
        b = b[3:]
        diag = H.diagonal()
        improved = False
        for _ in range(10):
            Hd = H + sp.diags(lam * (diag + 1e-9))
            dx = spla.spsolve(Hd.tocsc(), -b)
            x_new = x.copy()
            x_new[1:] += dx.reshape(-1, 3)
            x_new[:, 2] = _wrap(x_new[:, 2])
            err_new = errors(x_new)
            total_new, w_new = cost(err_new)
            if total_new <= total:
                x, err, w = x_new, err_new, w_new
                lam = max(lam / 3, 1e-9)
                done = total - total_new < tolerance * max(total, 1e-12)
                total = total_new
                improved = True
                break
            lam *= 5
        if not improved or done:
            break
    return x
