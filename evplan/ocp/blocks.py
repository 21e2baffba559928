"""An NLP assembled from stage blocks: derivatives of one small Function, scattered.

Every constraint and the objective of an eco-driving problem is a *linear* combination of
per-interval stage outputs ``y_k = stage(z_k, p)`` and of the decision variables ``x``:

``g = A_y·vec(Y) + A_x·x + b``,  ``f = c_y·vec(Y) + c_x·x + f_0``,

where ``z_k`` gathers the stage inputs of interval ``k`` from ``x`` (or constants) by a
fixed index map. So the Jacobian of ``g`` is ``A_y·blockdiag(∂y_k/∂z_k)·S + A_x`` and the
Hessian of the Lagrangian is ``Σ_k Sᵀ ∇²(μ_kᵀ y_k) S`` with ``μ = σ c_y + A_yᵀ λ``: the
dense derivatives of *one* stage (``n_y × n_z`` and ``n_z × n_z``), derived symbolically
once and evaluated with ``map`` over all intervals, are scattered into IPOPT's sparse
matrices by constant matrices computed here with numpy. Nothing differentiates the whole
NLP, so building it takes milliseconds instead of seconds, and the vehicle parameter
vector is the NLP parameter ``p``: one NLP serves every vehicle of the same structure.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from evplan.kernels import compiled


@dataclass(frozen=True)
class Linear:
    """Sparse triplets of a constant matrix: ``rows``, ``cols``, ``values``."""

    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray

    @staticmethod
    def of(rows, cols, values) -> Linear:
        r, c = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
        v = np.broadcast_to(np.asarray(values, dtype=float), r.shape).copy()
        return Linear(r, c, v)

    @staticmethod
    def cat(parts: list[Linear]) -> Linear:
        if not parts:
            return Linear.of([], [], [])
        return Linear(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in ("rows", "cols", "values"))
        )

    def dm(self, n_rows: int, n_cols: int) -> ca.DM:
        """The matrix as a sparse ``casadi.DM`` (duplicates summed)."""
        return _triplet_dm(self.rows, self.cols, self.values, n_rows, n_cols)


def _triplet_dm(rows, cols, values, n_rows: int, n_cols: int) -> ca.DM:
    rows, cols, values = (np.asarray(a) for a in (rows, cols, values))
    if rows.size == 0:
        return ca.DM(n_rows, n_cols)
    key = cols.astype(np.int64) * n_rows + rows
    uniq, inv = np.unique(key, return_inverse=True)
    vals = np.zeros(uniq.size)
    np.add.at(vals, inv, values)
    sp = ca.Sparsity.triplet(n_rows, n_cols, (uniq % n_rows).tolist(), (uniq // n_rows).tolist())
    return ca.DM(sp, vals)


def _scatter(out_rows, out_cols, src, coef, n_rows: int, n_cols: int, n_src: int):
    """Sparsity of the pattern ``(out_rows, out_cols)`` and the map ``nz = T @ src_values``.

    Each entry ``e`` says: nonzero ``(out_rows[e], out_cols[e])`` gets ``coef[e]`` times
    source value ``src[e]``.
    """
    key = np.asarray(out_cols, dtype=np.int64) * n_rows + np.asarray(out_rows, dtype=np.int64)
    uniq, inv = np.unique(key, return_inverse=True)
    sp = ca.Sparsity.triplet(n_rows, n_cols, (uniq % n_rows).tolist(), (uniq // n_rows).tolist())
    T = _triplet_dm(inv, src, coef, uniq.size, n_src)
    return sp, T, inv


class StageBlockNLP:
    """The functions of an NLP ``min f(x, p) s.t. g(x, p)`` given by stage blocks.

    Parameters
    ----------
    stage : casadi.Function
        ``(z, p) -> y``, ``z`` of length ``n_z``, ``y`` of length ``n_y`` (SX inside).
    index : (N, n_z) int array
        For interval ``k`` and stage input ``j``, the index into ``x``, or −1 for a constant.
    const : (N, n_z) float array
        The constant inputs (where ``index`` is −1).
    a_y, a_x : Linear
        Rows of ``g`` in the stage outputs (column ``k·n_y + i``) and in ``x``.
    b : (m,) array
        Constant part of ``g``.
    c_y : (N, n_y) array, c_x : (n_x,) array, f0 : float
        The objective's linear parts.
    n_x, n_p : int
        Sizes of ``x`` and ``p``.
    full : bool
        The Hessian of the Lagrangian with both triangles, and its function returning the
        Lagrangian's gradient first (FATROP's form); else the upper triangle (IPOPT's).
    """

    def __init__(self, stage, index, const, a_y, a_x, b, c_y, c_x, f0, n_x, n_p, *, full=False):
        index = np.asarray(index, dtype=np.int64)
        N, nz = index.shape
        ny = stage.size1_out(0)
        m = int(np.asarray(b).size)
        self.n_x, self.n_g, self.n_intervals = n_x, m, N
        x, p = ca.MX.sym("x", n_x), ca.MX.sym("p", n_p)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", m)

        # gather: vec(Z) = S x + z0 (Z is n_z x N, column k = z_k)
        k_of, j_of = np.nonzero(index >= 0)
        var = index[k_of, j_of]
        S = _triplet_dm(k_of * nz + j_of, var, np.ones(var.size), N * nz, n_x)
        z0 = np.where(index >= 0, 0.0, np.asarray(const, dtype=float)).reshape(-1)  # row-major
        Z = ca.reshape(ca.mtimes(S, x) + ca.DM(z0), nz, N)
        A_y, A_x = a_y.dm(m, N * ny), a_x.dm(m, n_x)
        cy = np.asarray(c_y, dtype=float).reshape(-1)  # index k*n_y + i

        # stage derivatives, dense, mapped: J is n_y x (n_z N), H is n_z x (n_z N)
        zs, ps, mu = ca.SX.sym("z", nz), ca.SX.sym("p", n_p), ca.SX.sym("mu", ny)
        ys = stage(zs, ps)
        jac = ca.Function("stage_jac", [zs, ps], [ca.densify(ca.jacobian(ys, zs))])
        hess = ca.Function(
            "stage_hess", [zs, ps, mu], [ca.densify(ca.hessian(ca.dot(mu, ys), zs)[0])]
        )
        # compiled once per stage source (vehicle structure, route geometry), else interpreted
        (stage, jac, hess), self.kernels = compiled(
            "ocp_stage", [stage, jac, hess], differentiable=(0,)
        )
        Y = stage.map(N)(Z, p)  # n_y x N
        g = ca.mtimes(A_y, ca.vec(Y)) + ca.mtimes(A_x, x) + ca.DM(np.asarray(b, dtype=float))
        f = ca.dot(ca.DM(cy), ca.vec(Y)) + ca.dot(ca.DM(np.asarray(c_x, dtype=float)), x) + f0
        Jv = ca.vec(jac.map(N)(Z, p))  # index (k n_z + j) n_y + i
        MU = ca.reshape(ca.mtimes(A_y.T, lam_g) + lam_f * ca.DM(cy), ny, N)
        Hv = ca.vec(hess.map(N)(Z, p, MU))  # index (k n_z + j2) n_z + j1

        # jac_g: entries (r, x[index[k, j]]) += A_y[r, k n_y + i] * J_k[i, j], plus A_x
        ay_k, ay_i = a_y.cols // ny, a_y.cols % ny
        rows, cols, src, coef = [], [], [], []
        for j in range(nz):
            c = index[ay_k, j]
            ok = c >= 0
            rows.append(a_y.rows[ok])
            cols.append(c[ok])
            src.append((ay_k[ok] * nz + j) * ny + ay_i[ok])
            coef.append(a_y.values[ok])
        n_j = N * nz * ny
        rows += [a_x.rows]
        cols += [a_x.cols]
        src += [np.full(a_x.rows.size, n_j)]  # a constant source: the value 1 appended
        coef += [a_x.values]
        sp, T, _ = _scatter(*(np.concatenate(a) for a in (rows, cols, src, coef)), m, n_x, n_j + 1)
        jac_g = ca.MX(sp, ca.mtimes(T, ca.vertcat(Jv, 1)))

        # grad_f: entries x[index[k, j]] += c_y[k, i] * J_k[i, j], plus c_x
        kk, ii = np.nonzero(np.asarray(c_y, dtype=float).reshape(N, ny) != 0)
        gc, gs, gv = [], [], []
        for j in range(nz):
            c = index[kk, j]
            ok = c >= 0
            gc.append(c[ok])
            gs.append((kk[ok] * nz + j) * ny + ii[ok])
            gv.append(cy[kk[ok] * ny + ii[ok]])
        G = _triplet_dm(np.concatenate(gc), np.concatenate(gs), np.concatenate(gv), n_x, n_j)
        grad_f = ca.mtimes(G, Jv) + ca.DM(np.asarray(c_x, dtype=float))

        # hess_lag (upper triangle): (x[index[k, j1]], x[index[k, j2]]) += H_k[j1, j2]
        hr, hc, hs = [], [], []
        for j1 in range(nz):
            for j2 in range(nz):
                c1, c2 = index[:, j1], index[:, j2]
                ok = (c1 >= 0) & (c2 >= 0) & ((c1 <= c2) | full)
                ks = np.flatnonzero(ok)
                hr.append(c1[ok])
                hc.append(c2[ok])
                hs.append((ks * nz + j2) * nz + j1)
        hr, hc, hs = (np.concatenate(a) for a in (hr, hc, hs))
        sp_h, T_h, _ = _scatter(hr, hc, hs, np.ones(hs.size), n_x, n_x, N * nz * nz)
        hess_lag = ca.MX(sp_h, ca.mtimes(T_h, Hv))

        self.x, self.p, self.f, self.g = x, p, f, g
        self.grad_f = ca.Function("grad_f", [x, p], [f, grad_f], ["x", "p"], ["f", "grad_f_x"])
        self.jac_g = ca.Function("jac_g", [x, p], [g, jac_g], ["x", "p"], ["g", "jac_g_x"])
        if full:  # FATROP asks for the Lagrangian's gradient with its Hessian
            grad_lag = lam_f * grad_f + ca.mtimes(jac_g.T, lam_g)
            self.hess_lag = ca.Function(
                "hess_lag",
                [x, p, lam_f, lam_g],
                [grad_lag, hess_lag],
                ["x", "p", "lam_f", "lam_g"],
                ["grad_gamma_x", "hess_gamma_x_x"],
            )
        else:
            self.hess_lag = ca.Function(
                "hess_lag",
                [x, p, lam_f, lam_g],
                [hess_lag],
                ["x", "p", "lam_f", "lam_g"],
                ["hess_gamma_x_x"],
            )
        self.outputs_y = ca.Function("stage_outputs", [x, p], [Y])

    def solver(self, name: str, opts: dict, plugin: str = "ipopt") -> ca.Function:
        """An ``nlpsol`` (IPOPT, or FATROP for a stage-ordered NLP built ``full``) that
        uses the assembled derivatives."""
        nlp = {"x": self.x, "p": self.p, "f": self.f, "g": self.g}
        derivatives = {"grad_f": self.grad_f, "jac_g": self.jac_g, "hess_lag": self.hess_lag}
        if plugin != "ipopt":  # taken from the function cache by the names nlpsol asks for
            x, p = self.x, self.p
            lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
            cache = {
                "nlp_grad_f": ca.Function("nlp_grad_f", [x, p], [self.grad_f(x, p)[1]]),
                "nlp_jac_g": ca.Function("nlp_jac_g", [x, p], self.jac_g(x, p)),
                "nlp_hess_l": ca.Function(
                    "nlp_hess_l", [x, p, lf, lg], self.hess_lag(x, p, lf, lg)
                ),
            }
            derivatives = {"cache": cache}
        # the multipliers of p are not needed (and would differentiate the kernels again)
        return ca.nlpsol(name, plugin, nlp, {**opts, **derivatives, "calc_lam_p": False})
