"""The transcription's NLP in stage order, for a structure-exploiting solver (FATROP).

FATROP solves an optimal-control NLP by a Riccati recursion over its stages. It needs
the variables ordered stage by stage, ``(x_0, u_0, x_1, u_1, …)``, and the rows stage by
stage: first the rows that define the next stage's state, ``x_{k+1} − F_k(x_k, u_k) = 0``
(coefficient exactly 1 on ``x_{k+1}``), then the stage's other rows, which may depend on
``(x_k, u_k)`` only. The Hessian of the Lagrangian must be block diagonal in the stages.

The one transcription (:class:`evplan.ocp.transcription.Transcription`) states every NLP
as stage calls ``y_k = stage(z_k, p)`` with rows linear in the outputs and the
variables, so it is put in that order mechanically, without a second statement of the
problem (:func:`lift`):

* **stage** ``k`` is interval ``k``;
* a **control** of stage ``k`` is a variable the transcription first uses there (as a
  stage input of interval ``k``, or in a row placed there): e.g. the speed at the next
  sample and the SOC after the interval;
* a **state** of stage ``k`` is a copy of a variable first used earlier and still used
  (the speed at the sample, the one before it for the jerk bound, the SOC …): the
  dynamics ``x_{k+1} = x_k`` or ``x_{k+1} = u_k`` carry it; the model's recurrences
  (``soc_{k+1} − step(…)``) are rows of stage ``k`` like any other;
* a row that sums over many stages (a phase's distance, the trip time) becomes a
  **running sum**: a state ``r`` with ``r_{k+1} = r_k + (stage k's terms)`` and the
  bounds on ``r_s + (stage s's terms)`` at its last stage ``s``, unless carrying its few
  variables to one stage is cheaper.

The lifted NLP has the same optimum; :class:`Lifted` maps a point and its multipliers
between the two. The block NLP functions (:class:`evplan.ocp.blocks.StageBlockNLP`) are
built for the lifted arrays as for the original ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evplan.ocp.blocks import Linear


@dataclass(frozen=True)
class Assembled:
    """The arrays of a transcribed NLP (see :class:`evplan.ocp.blocks.StageBlockNLP`)."""

    index: np.ndarray  # (N, n_z) variable of each stage input, or -1
    const: np.ndarray  # (N, n_z)
    a_y: Linear  # rows in the stage outputs (column k n_y + i)
    a_x: Linear  # rows in the variables
    b: np.ndarray
    c_y: np.ndarray  # (N, n_y)
    c_x: np.ndarray
    f0: float
    lbx: np.ndarray
    ubx: np.ndarray
    x0: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray

    @property
    def n_x(self) -> int:
        return self.lbx.size

    @property
    def n_g(self) -> int:
        return self.lbg.size


@dataclass
class Lifted:
    """An NLP in stage order and its map to the original one.

    Attributes
    ----------
    nlp : Assembled
        The stage-ordered NLP.
    nx, nu, ng : list of int
        States, controls and other rows of each stage (FATROP's ``nx``, ``nu``, ``ng``).
    home : numpy.ndarray
        For each original variable, its copy where it is first used (a control).
    copy : numpy.ndarray
        For each lifted variable that copies an original one, that variable (else −1).
    row_of : numpy.ndarray
        For each original row, the lifted row bearing its bounds.
    sum_states : numpy.ndarray
        The lifted index of each running-sum state.
    sum_terms : Linear
        Each running-sum state (row) as a sum over the original point's stage outputs
        (column ``k n_y + i``) and variables (column ``N n_y + j``).
    """

    nlp: Assembled
    nx: list[int]
    nu: list[int]
    ng: list[int]
    home: np.ndarray
    copy: np.ndarray
    row_of: np.ndarray
    sum_states: np.ndarray
    sum_terms: Linear
    n_y: int
    n_calls: int

    def x_to_lifted(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The lifted point of an original point ``x`` whose stage outputs are ``y``
        (``N × n_y``): the copies, and the running sums evaluated."""
        out = np.zeros(self.copy.size)
        c = self.copy >= 0
        out[c] = x[self.copy[c]]
        if self.sum_states.size:
            src = np.concatenate([np.asarray(y, float).reshape(-1), x])
            vals = np.zeros(self.sum_states.size)
            np.add.at(vals, self.sum_terms.rows, self.sum_terms.values * src[self.sum_terms.cols])
            out[self.sum_states] = vals
        return out

    def x_from_lifted(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x)[self.home]

    def lam_from_lifted(self, lam_g: np.ndarray, lam_x: np.ndarray):
        return np.asarray(lam_g)[self.row_of], np.asarray(lam_x)[self.home]


def _rows_of(lin: Linear, n_rows: int) -> list[np.ndarray]:
    """The entries of each row of ``lin`` (indices into its triplets)."""
    order = np.argsort(lin.rows, kind="stable")
    bounds = np.searchsorted(lin.rows[order], np.arange(n_rows + 1))
    return [order[bounds[r] : bounds[r + 1]] for r in range(n_rows)]


def lift(nlp: Assembled, n_y: int, group: int = 1) -> Lifted:
    """The NLP ``nlp`` in stage order (see the module docstring).

    Parameters
    ----------
    nlp : Assembled
    n_y : int
        Outputs per stage call.
    group : int
        Consecutive intervals per stage (fewer, larger stages).
    """
    n_calls = nlp.index.shape[0]
    N = -(-n_calls // group)  # stages
    stage_of = np.arange(n_calls) // group
    n_x, m = nlp.n_x, nlp.n_g
    # -- where each variable is first and last used by a stage call
    first = np.full(n_x, N, dtype=np.int64)
    last = np.full(n_x, -1, dtype=np.int64)
    k_of, j_of = np.nonzero(nlp.index >= 0)
    var = nlp.index[k_of, j_of]
    np.minimum.at(first, var, stage_of[k_of])
    np.maximum.at(last, var, stage_of[k_of])
    y_rows, x_rows = _rows_of(nlp.a_y, m), _rows_of(nlp.a_x, m)
    y_stage = stage_of[nlp.a_y.cols // n_y]
    # variables no stage uses (slacks): placed at the earliest stage of a row they are
    # in (a row of such variables only: once the others are placed; else stage 0)
    for attempt in range(3):
        for r in range(m):
            xs = nlp.a_x.cols[x_rows[r]]
            free = xs[first[xs] == N]
            if not free.size:
                continue
            known = [*y_stage[y_rows[r]], *first[xs][first[xs] < N]]
            if known or attempt == 2:
                first[free] = min(known) if known else 0
    first[first == N] = 0  # in no stage and no row: a control of the first stage
    last = np.maximum(last, first)

    # -- each row: a stage row, or a running sum
    kind = np.zeros(m, dtype=np.int64)  # 0 stage row, 1 running sum
    at = np.zeros(m, dtype=np.int64)  # its (last) stage
    for r in range(m):
        ys = np.unique(y_stage[y_rows[r]])
        xs = nlp.a_x.cols[x_rows[r]]
        stages = np.concatenate([ys, first[xs]])
        s = int(stages.max()) if stages.size else 0
        s0 = int(stages.min()) if stages.size else 0
        carry = int(np.maximum(s - last[xs], 0).sum()) if xs.size else 0
        if ys.size <= 1 and (not ys.size or ys[0] == s) and carry <= s - s0:
            last[xs] = np.maximum(last[xs], s)
            at[r] = s
        else:
            kind[r], at[r] = 1, s

    # -- the lifted variables, stage by stage: states (copies, sums), then controls
    sums = [r for r in range(m) if kind[r] == 1]
    sum_first = {}
    sum_terms = {}  # row -> list of (stage, kind, col, coef)
    for r in sums:
        terms = [
            (int(y_stage[e]), "y", int(nlp.a_y.cols[e]), float(nlp.a_y.values[e]))
            for e in y_rows[r]
        ]
        terms += [
            (int(first[nlp.a_x.cols[e]]), "x", int(nlp.a_x.cols[e]), float(nlp.a_x.values[e]))
            for e in x_rows[r]
        ]
        sum_terms[r] = terms
        sum_first[r] = min(t[0] for t in terms)
    pos_var: dict[tuple[int, int], int] = {}  # (variable, stage) -> lifted index
    pos_sum: dict[tuple[int, int], int] = {}  # (row, stage) -> lifted index of r_k
    lb, ub, guess, copy = [], [], [], []
    nx, nu = [], []
    by_first = [[] for _ in range(N)]
    for j in np.argsort(first, kind="stable"):
        by_first[first[j]].append(int(j))
    live_vars: list[int] = []
    state_list: list[list[tuple[str, int]]] = []  # each stage's states, in order
    n_lift = 0
    for k in range(N):
        live_vars = [j for j in live_vars if last[j] >= k]
        live_sums = [r for r in sums if sum_first[r] < k <= at[r]]
        nx.append(len(live_vars) + len(live_sums))
        state_list.append([("x", j) for j in live_vars] + [("r", r) for r in live_sums])
        for j in live_vars:
            pos_var[j, k] = n_lift
            lb.append(-np.inf), ub.append(np.inf), guess.append(nlp.x0[j]), copy.append(j)
            n_lift += 1
        for r in live_sums:
            pos_sum[r, k] = n_lift
            lb.append(-np.inf), ub.append(np.inf), guess.append(0.0), copy.append(-1)
            n_lift += 1
        nu.append(len(by_first[k]))
        for j in by_first[k]:
            pos_var[j, k] = n_lift
            lb.append(nlp.lbx[j]), ub.append(nlp.ubx[j]), guess.append(nlp.x0[j])
            copy.append(j)
            n_lift += 1
        live_vars = [*live_vars, *by_first[k]]
    home = np.array([pos_var[j, first[j]] for j in range(n_x)], dtype=np.int64)

    # -- the rows, stage by stage: the next state's definitions, then the stage's rows
    AY: list[tuple[int, int, float]] = []
    AX: list[tuple[int, int, float]] = []
    B, LO, HI = [], [], []
    row_of = np.zeros(m, dtype=np.int64)
    ng = [0] * N
    stage_rows = [[] for _ in range(N)]
    for r in range(m):
        stage_rows[at[r]].append(r)
    # a running sum's value as original terms (columns: y at k n_y + i, then x at N n_y + j)
    S_state, S_col, S_val = [], [], []

    def new_row(lo, hi, b=0.0):
        LO.append(lo), HI.append(hi), B.append(b)
        return len(LO) - 1

    def terms_at(r, k, row, sign=1.0):
        for s, what, col, coef in sum_terms[r]:
            if s == k:
                if what == "y":
                    AY.append((row, col, sign * coef))
                else:
                    AX.append((row, pos_var[col, k], sign * coef))

    for k in range(N):
        for what, j in state_list[k + 1] if k + 1 < N else ():
            if what == "x":  # a copy carried on: x_{k+1} = its copy at stage k
                row = new_row(0.0, 0.0)
                AX.append((row, pos_var[j, k + 1], 1.0))
                AX.append((row, pos_var[j, k], -1.0))
            else:  # a running sum: r_{k+1} = r_k + stage k's terms
                i = pos_sum[j, k + 1]
                row = new_row(0.0, 0.0)
                AX.append((row, i, 1.0))
                if (j, k) in pos_sum:
                    AX.append((row, pos_sum[j, k], -1.0))
                terms_at(j, k, row, -1.0)
                for s, kind_, col, coef in sum_terms[j]:
                    if s <= k:
                        S_state.append(i)
                        S_col.append(col if kind_ == "y" else n_calls * n_y + col)
                        S_val.append(coef)
        for r in stage_rows[k]:
            row = row_of[r] = new_row(nlp.lbg[r], nlp.ubg[r], nlp.b[r])
            ng[k] += 1
            if kind[r] == 1:
                if (r, k) in pos_sum:
                    AX.append((row, pos_sum[r, k], 1.0))
                terms_at(r, k, row)
            else:
                for e in y_rows[r]:
                    AY.append((row, int(nlp.a_y.cols[e]), float(nlp.a_y.values[e])))
                for e in x_rows[r]:
                    j = int(nlp.a_x.cols[e])
                    AX.append((row, pos_var[j, k], float(nlp.a_x.values[e])))

    index = np.where(
        nlp.index >= 0,
        np.vectorize(lambda j, k: pos_var.get((j, k), -1), otypes=[np.int64])(
            nlp.index, stage_of[:, None] + 0 * nlp.index
        ),
        -1,
    )
    c_x = np.zeros(n_lift)
    np.add.at(c_x, home, nlp.c_x)

    def lin(t):
        a = np.asarray(t, dtype=float).reshape(-1, 3)
        return Linear.of(a[:, 0], a[:, 1], a[:, 2])

    lifted = Assembled(
        index=index,
        const=nlp.const,
        a_y=lin(AY),
        a_x=lin(AX),
        b=np.asarray(B, float),
        c_y=nlp.c_y,
        c_x=c_x,
        f0=nlp.f0,
        lbx=np.asarray(lb, float),
        ubx=np.asarray(ub, float),
        x0=np.asarray(guess, float),
        lbg=np.asarray(LO, float),
        ubg=np.asarray(HI, float),
    )
    states = np.unique(np.asarray(S_state, dtype=np.int64))
    rows = np.searchsorted(states, np.asarray(S_state, dtype=np.int64))
    return Lifted(
        nlp=lifted,
        nx=nx,
        nu=nu,
        ng=ng,
        home=home,
        copy=np.asarray(copy, dtype=np.int64),
        row_of=row_of,
        sum_states=states,
        sum_terms=Linear.of(rows, S_col, S_val),
        n_y=n_y,
        n_calls=n_calls,
    )


__all__ = ["Assembled", "Lifted", "lift"]
