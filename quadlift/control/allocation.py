"""Cable-tension distribution (paper eqs. 46-48).

Find the tensions ``f`` (one per cable) that produce the total cable force
``u`` the payload needs along the desired unit cable directions ``D`` (3 x N
columns) with the least weighted effort::

    minimize 1/2 f^T A f   s.t.  D f = u,  t_min <= f_i <= t_max

``A`` is positive diagonal (``weights``, default all ones). The QP runs every control tick
and is tiny (N variables, 3 equalities, a box), so it is solved exactly by compiled
active-set methods, a few microseconds per tick with no call into a solver library:
proxsuite, built once and warm-started, took 15-25 us per solve plus its Python binding,
the largest single cost of the in-process loop; it remains the tests' reference solver.

The paper gives no ``T_max``; the caller chooses it (``t_max`` is required).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["TensionAllocator", "closed_form_tensions"]

# Weight of the effort term in the least-squares fallback, relative to the
# force-error term: small, so force error dominates, but nonzero so the answer
# is unique (D has a null space) and is the least-effort one among ties.
_FALLBACK_REG = 1e-8
# Outcomes of ``allocate`` and the status each gives (TensionAllocator.last_status).
OPTIMAL, _INFEASIBLE, _QP_FAILED, _LSQ_FAILED, _NONFINITE = 0, 1, 2, 3, 4
_STATUS = ("optimal", "fallback:infeasible", "fallback:max_iter", "fallback:solver_error",
           "fallback:nonfinite_input")


@njit(cache=True)
def _chol_solve(h, free, nf, rhs, out):
    """Solve H_FF x = rhs_F for the nf free indices ``free[:nf]`` by Cholesky; False if not PD."""
    lo = np.zeros((nf, nf))
    for a in range(nf):
        for b in range(a + 1):
            acc = h[free[a], free[b]]
            for k in range(b):
                acc -= lo[a, k] * lo[b, k]
            if a == b:
                if acc <= 0.0:
                    return False
                lo[a, a] = np.sqrt(acc)
            else:
                lo[a, b] = acc / lo[b, b]
    y = np.empty(nf)
    for a in range(nf):
        acc = rhs[a]
        for k in range(a):
            acc -= lo[a, k] * y[k]
        y[a] = acc / lo[a, a]
    for a in range(nf - 1, -1, -1):
        acc = y[a]
        for k in range(a + 1, nf):
            acc -= lo[k, a] * out[k]
        out[a] = acc / lo[a, a]
    return True


@njit(cache=True, inline="always")
def _first_bound(i, xi, target, lo_i, hi_i, alpha, block, side):
    """The active-set ratio test for one free variable: moving x_i toward ``target``, does its
    bound stop the step before ``alpha``? Returns the (alpha, index, side) that stops first."""
    step = target - xi
    if step < 0.0 and target < lo_i:
        ratio = (lo_i - xi) / step
        if ratio < alpha:
            return ratio, i, -1
    elif step > 0.0 and target > hi_i:
        ratio = (hi_i - xi) / step
        if ratio < alpha:
            return ratio, i, 1
    return alpha, block, side


@njit(cache=True)
def box_qp(h, c, lo, hi, x):
    """argmin 1/2 x^T H x - c^T x subject to lo <= x <= hi, H symmetric positive definite.

    Exact primal active-set method (Nocedal & Wright, Numerical Optimization, 16.3): ``x``
    (in: a starting point, clipped into the box; out: the optimum) stays feasible; each
    iteration solves the free variables' equality problem, steps to it or to the first
    bound in the way (which joins the active set), and releases the active bound with
    the most negative multiplier once the free problem is solved. Finite for strictly
    convex problems; returns the number of iterations, or -1 if H_FF was not positive
    definite or the iteration bound (8 n + 8) was reached (x is then still feasible).
    """
    n = x.shape[0]
    state = np.zeros(n, dtype=np.int64)  # 0 free, -1 at lo, +1 at hi
    for i in range(n):
        if x[i] <= lo[i]:
            x[i], state[i] = lo[i], -1
        elif x[i] >= hi[i]:
            x[i], state[i] = hi[i], 1
    free = np.empty(n, dtype=np.int64)
    rhs = np.empty(n)
    sol = np.empty(n)
    for it in range(8 * n + 8):
        nf = 0
        for i in range(n):
            if state[i] == 0:
                free[nf] = i
                nf += 1
        if nf > 0:
            for a in range(nf):
                i = free[a]
                acc = c[i]
                for k in range(n):
                    if state[k] != 0:
                        acc -= h[i, k] * x[k]
                rhs[a] = acc
            if not _chol_solve(h, free, nf, rhs, sol):
                return -1
            # step from x toward the free optimum, stopping at the first bound
            alpha, block, side = 1.0, -1, 0
            for a in range(nf):
                i = free[a]
                alpha, block, side = _first_bound(i, x[i], sol[a], lo[i], hi[i], alpha, block, side)
            for a in range(nf):
                i = free[a]
                x[i] += alpha * (sol[a] - x[i])
            if block >= 0:
                x[block] = lo[block] if side < 0 else hi[block]
                state[block] = side
                continue
            for a in range(nf):  # exactly the free optimum (no round-off drift)
                x[free[a]] = min(max(sol[a], lo[free[a]]), hi[free[a]])
        # multipliers of the active bounds: gradient g = H x - c
        worst, worst_i = 0.0, -1
        for i in range(n):
            if state[i] == 0:
                continue
            g = -c[i]
            for k in range(n):
                g += h[i, k] * x[k]
            viol = -g if state[i] < 0 else g  # at lo optimal iff g >= 0, at hi iff g <= 0
            if viol > worst:
                worst, worst_i = viol, i
        if worst_i < 0 or worst <= 1e-12 * (1.0 + abs(c[worst_i])):
            return it + 1
        state[worst_i] = 0
    return -1


@njit(cache=True)
def bounded_lsq(m, rhs, lo, hi, x):
    """argmin ||M x - rhs||^2 over lo <= x <= hi (M with full column rank), by ``box_qp``.

    The normal equations are formed by loops: for these few columns a BLAS call costs more."""
    rows, n = m.shape
    h = np.empty((n, n))
    c = np.empty(n)
    for i in range(n):
        acc = 0.0
        for k in range(rows):
            acc += m[k, i] * rhs[k]
        c[i] = acc
        for j in range(i + 1):
            acc = 0.0
            for k in range(rows):
                acc += m[k, i] * m[k, j]
            h[i, j] = acc
            h[j, i] = acc
    return box_qp(h, c, lo, hi, x)


@njit(cache=True)
def eq_box_qp(d, u, a, lo, hi, x):
    """argmin 1/2 sum a_i x_i^2 subject to D x = u and lo <= x <= hi, from a feasible ``x``.

    Primal active-set method on the bounds with the three equalities always active (Nocedal
    & Wright 16.3). ``x`` (in: inside the box with D x = u up to round-off, e.g. the bounded
    least squares' answer; out: the optimum) stays feasible. The working set starts empty; an
    iteration solves the free tensions' equality problem in closed form, f_F = A_F^-1 D_F^T
    lam with (D_F A_F^-1 D_F^T) lam = u - D_W f_W (a 3 x 3 Cholesky), steps to it or to the
    first bound in the way (which joins the set), and once there releases the bound whose
    multiplier a_i f_i - d_i . lam has the wrong sign. Returns the number of iterations, or
    -1 if the free directions stop spanning 3-D or the bound (8 n + 8) is reached.
    """
    n = x.shape[0]
    state = np.zeros(n, dtype=np.int64)  # 0 free, -1 at lo, +1 at hi
    sol = np.empty(n)
    mat = np.empty((3, 3))
    r = np.empty(3)
    lam = np.empty(3)
    for it in range(8 * n + 8):
        mat[:, :] = 0.0
        r[0], r[1], r[2] = u[0], u[1], u[2]
        for i in range(n):
            if state[i] != 0:
                for j in range(3):
                    r[j] -= d[j, i] * x[i]
            else:
                inv = 1.0 / a[i]
                for j in range(3):
                    for k in range(j + 1):
                        mat[j, k] += d[j, i] * d[k, i] * inv
        # Cholesky of the 3 x 3 (lower triangle), relative pivot test for a spanning set
        scale = max(mat[0, 0], mat[1, 1], mat[2, 2])
        l00 = mat[0, 0]
        if not l00 > 1e-12 * scale:
            return -1
        l00 = np.sqrt(l00)
        l10, l20 = mat[1, 0] / l00, mat[2, 0] / l00
        l11 = mat[1, 1] - l10 * l10
        if not l11 > 1e-12 * scale:
            return -1
        l11 = np.sqrt(l11)
        l21 = (mat[2, 1] - l20 * l10) / l11
        l22 = mat[2, 2] - l20 * l20 - l21 * l21
        if not l22 > 1e-12 * scale:
            return -1
        l22 = np.sqrt(l22)
        y0 = r[0] / l00
        y1 = (r[1] - l10 * y0) / l11
        y2 = (r[2] - l20 * y0 - l21 * y1) / l22
        lam[2] = y2 / l22
        lam[1] = (y1 - l21 * lam[2]) / l11
        lam[0] = (y0 - l10 * lam[1] - l20 * lam[2]) / l00
        alpha, block, side = 1.0, -1, 0
        for i in range(n):
            if state[i] != 0:
                continue
            sol[i] = (d[0, i] * lam[0] + d[1, i] * lam[1] + d[2, i] * lam[2]) / a[i]
            alpha, block, side = _first_bound(i, x[i], sol[i], lo[i], hi[i], alpha, block, side)
        if block >= 0:
            for i in range(n):
                if state[i] == 0:
                    x[i] += alpha * (sol[i] - x[i])
            x[block] = lo[block] if side < 0 else hi[block]
            state[block] = side
            continue
        for i in range(n):
            if state[i] == 0:
                x[i] = sol[i]
        worst, worst_i = 0.0, -1
        for i in range(n):
            if state[i] == 0:
                continue
            g = a[i] * x[i] - (d[0, i] * lam[0] + d[1, i] * lam[1] + d[2, i] * lam[2])
            viol = -g if state[i] < 0 else g  # at lo optimal iff g >= 0, at hi iff g <= 0
            if viol > worst:
                worst, worst_i = viol, i
        if worst_i < 0 or worst <= 1e-12 * (1.0 + a[worst_i] * abs(x[worst_i])):
            return it + 1
        state[worst_i] = 0
    return -1


@njit(cache=True)
def allocate(d, u, row_w, ls_m, ls_rhs, a, lo, hi, x_ls, resid, f):
    """One tick's distribution into ``f``; returns the outcome code (``_STATUS``).

    The bounded least squares (warm-started from ``x_ls``, its previous answer) decides
    feasibility exactly: ``u`` is inside the force cone of the bounded tensions iff its
    residual is ~0. Feasible, ``eq_box_qp`` goes on from it to the least-effort optimum.
    Non-finite input or a failed least squares leaves ``f`` as it was (the caller's hold);
    ``resid`` is D f - u of the answer."""
    n = f.shape[0]
    for j in range(3):
        if not np.isfinite(u[j]):
            return _NONFINITE
        for i in range(n):
            if not np.isfinite(d[j, i]):
                return _NONFINITE
            ls_m[j, i] = d[j, i] * row_w[j]
        ls_rhs[j] = u[j] * row_w[j]
    ok = bounded_lsq(ls_m, ls_rhs, lo, hi, x_ls) >= 0
    for i in range(n):
        ok = ok and np.isfinite(x_ls[i])
    if not ok:
        for i in range(n):
            x_ls[i] = lo[i]  # never warm-start from a failed iterate
        return _LSQ_FAILED
    tol = 1e-6 * (1.0 + max(abs(u[0]), abs(u[1]), abs(u[2])))
    code = OPTIMAL
    for j in range(3):
        r = -u[j]
        for i in range(n):
            r += d[j, i] * x_ls[i]
        if abs(r) > tol:
            code = _INFEASIBLE
    for i in range(n):
        f[i] = x_ls[i]
    if code == OPTIMAL and eq_box_qp(d, u, a, lo, hi, f) < 0:
        for i in range(n):
            f[i] = x_ls[i]
        code = _QP_FAILED
    for i in range(n):  # exactly within the box (a full step lands on the free optimum)
        f[i] = min(max(f[i], lo[i]), hi[i])
    for j in range(3):
        resid[j] = -u[j]
        for i in range(n):
            resid[j] += d[j, i] * f[i]
    return code


def _as_weights(n: int, weights) -> np.ndarray:
    a = np.ones(n) if weights is None else np.broadcast_to(np.asarray(weights, float), (n,))
    if not (np.all(np.isfinite(a)) and np.all(a > 0.0)):
        raise ValueError("weights must be finite and positive")
    return np.array(a, dtype=float)


def closed_form_tensions(directions, u, weights=None) -> np.ndarray:
    """Bound-free optimum f = A^-1 D^T (D A^-1 D^T)^-1 u.

    The test oracle for the QP: equal to it whenever no bound is active.
    Requires rank(D) = 3 (paper Assumption 4).
    """
    d = np.asarray(directions, dtype=float)
    a_inv = 1.0 / _as_weights(d.shape[1], weights)
    dai = d * a_inv  # D A^-1
    lam = np.linalg.solve(dai @ d.T, np.asarray(u, dtype=float))
    return dai.T @ lam


class TensionAllocator:
    """Bounded tension distribution: exact, compiled, never raising on bad data.

    ``solve`` never returns a value outside ``[t_min, t_max]``. Every call first solves the
    bounded least squares

        argmin ||W (D f - u)||^2 + 1e-8 min(W)^2 f^T A f / max(A),   t_min <= f <= t_max

    exactly (``bounded_lsq``: a compiled primal active-set method, tested against scipy's
    bvls); ``W = diag(row_weights)``. Its residual decides feasibility: ``u`` is inside the
    force cone of the bounded tensions iff the residual is ~0 (<= 1e-6 (1 + |u|_inf)).
    Outcomes (``last_status``):

    * ``"optimal"``: feasible, and ``eq_box_qp`` went on from the least-squares answer to the
      QP's optimum (tested against proxsuite and against enumeration of the active sets);
      D f = u to round-off.
    * ``"fallback:infeasible"``: ``u`` is outside the cone; the least-squares answer is
      returned (the tensions closest to producing ``u``; with ``row_weights`` = (1, 1, w < 1)
      the vertical error is traded first, so the horizontal force, which only tensions can
      carry, is kept). ``last_residual`` says how much force is missing.
    * ``"fallback:max_iter"``: feasible, but the QP's active set did not settle within its
      iteration bound or the free directions stopped spanning 3-D (rank-deficient ``D``);
      the least-squares answer is returned (the QP optimum up to the 1e-8 regularization).
    * ``"fallback:solver_error"``: the least squares failed; the previous answer is held.
    * ``"fallback:nonfinite_input"``: NaN/inf in ``directions`` or ``u``. The previous
      returned answer is held (zero-order hold, always within bounds), or
      ``clip(0, t_min, t_max)`` before any solve.

    Every fallback increments ``fallbacks``. Shape errors (a programming bug, not bad data)
    raise ``ValueError``. Directions are used as given (callers pass unit vectors); they are
    not renormalized.
    """

    def __init__(self, n: int, t_max: float, t_min: float = 0.0, weights=None,
                 row_weights=(1.0, 1.0, 1.0)):
        if n < 1:
            raise ValueError("n must be >= 1")
        if not (math.isfinite(t_min) and math.isfinite(t_max) and t_min < t_max):
            raise ValueError("need finite t_min < t_max")
        self.n = int(n)
        self.t_min = float(t_min)
        self.t_max = float(t_max)
        self.weights = _as_weights(self.n, weights)
        self._row_w = np.asarray(row_weights, dtype=float).reshape(3)
        if not (np.all(np.isfinite(self._row_w)) and np.all(self._row_w > 0.0)):
            raise ValueError("row_weights must be finite and positive")
        self.fallbacks = 0
        self.last_status = "none"
        self.last_residual = math.nan  # ||D f - u||_2 of the last returned answer

        self._lo = np.full(self.n, self.t_min)
        self._hi = np.full(self.n, self.t_max)
        self._last = np.clip(np.zeros(self.n), self.t_min, self.t_max)
        # Least-squares system [W D; sqrt(reg A)] f ~ [W u; 0] (rows 0-2 filled per call;
        # reg relative to the smallest row weight, so the effort term stays negligible).
        self._ls_M = np.zeros((3 + self.n, self.n))
        reg = _FALLBACK_REG * float(self._row_w.min()) ** 2
        self._ls_M[3:, :] = np.diag(np.sqrt(reg * self.weights / self.weights.max()))
        self._ls_rhs = np.zeros(3 + self.n)
        self._ls_x = np.full(self.n, self.t_min)  # warm start: the previous answer
        self._resid = np.zeros(3)

    @property
    def kernel_args(self) -> tuple:
        """``allocate``'s arguments after ``d`` and ``u`` and before ``f``, for a compiled
        caller that runs the distribution inside its own tick (then ``account`` its code)."""
        return (self._row_w, self._ls_M, self._ls_rhs, self.weights, self._lo, self._hi, self._ls_x,
                self._resid)

    def account(self, code: int) -> None:
        """Record ``allocate``'s outcome: status, fallback count, residual."""
        self.last_status = _STATUS[code]
        if code != OPTIMAL:
            self.fallbacks += 1
        if code >= _LSQ_FAILED:  # the answer was held
            self.last_residual = math.nan
        else:
            r0, r1, r2 = self._resid
            self.last_residual = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)

    def solve(self, directions: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Tensions (N,) for directions (3, N) and total cable force u (3,)."""
        d = np.asarray(directions, dtype=float)
        u = np.asarray(u, dtype=float)
        if d.shape != (3, self.n) or u.shape != (3,):
            raise ValueError(f"expected directions (3, {self.n}) and u (3,)")
        f = self._last.copy()  # held unless the distribution succeeds
        self.account(allocate(d, u, *self.kernel_args, f))
        self._last = f
        return f.copy()


def _bench() -> None:  # pragma: no cover - timing print only
    import time

    ph = np.radians([25.0, -25.0, -25.0, 25.0])
    th = np.radians([25.0, 25.0, -25.0, -25.0])
    d0 = np.vstack([np.cos(ph) * np.sin(th), -np.sin(ph), np.cos(ph) * np.cos(th)])
    u0 = np.array([0.0, 0.0, 12 * 9.81])
    alloc = TensionAllocator(4, t_max=60.0)
    rng = np.random.default_rng(0)
    alloc.solve(d0, u0)

    def median_us(fn, k=3000):
        ts = np.empty(k)
        for i in range(k):
            args = fn(i)
            t0 = time.perf_counter()
            alloc.solve(*args)
            ts[i] = time.perf_counter() - t0
        return 1e6 * np.median(ts), 1e6 * ts.max()

    us = u0 + rng.normal(scale=2.0, size=(3000, 3))
    ds = d0 + 0.02 * rng.normal(size=(3000, 3, 4))
    ds /= np.linalg.norm(ds, axis=1, keepdims=True)
    cases = [
        ("fast path (u changes)", lambda i: (d0, us[i]), 3000),
        ("directions + u change", lambda i: (ds[i], us[i]), 3000),
        ("infeasible (u downwards)", lambda i: (d0, -us[i]), 300),
        ("beyond the cone (u_z + 150 N)", lambda i: (d0, us[i] + [0, 0, 150.0]), 300),
        ("alternating infeasible/feasible", lambda i: (d0, -us[i] if i % 2 else us[i]), 300),
    ]
    f0 = alloc.fallbacks
    for name, fn, k in cases:
        med, worst = median_us(fn, k)
        print(f"{name:36s} median {med:6.1f} us, max {worst:7.1f} us")
    print("fallbacks counted:", alloc.fallbacks - f0)


if __name__ == "__main__":  # pragma: no cover
    _bench()
