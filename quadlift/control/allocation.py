"""Cable-tension distribution (paper eqs. 46-48).

Find the tensions ``f`` (one per cable) that produce the total cable force
``u`` the payload needs along the desired unit cable directions ``D`` (3 x N
columns) with the least weighted effort::

    minimize 1/2 f^T A f   s.t.  D f = u,  t_min <= f_i <= t_max

``A`` is positive diagonal (``weights``, default all ones). With N = 4 cables
and rank-3 ``D`` the feasible set is a segment of a line, so the QP is tiny; it
runs every control tick, so the solver object is built once and only the data
that changed is pushed into it (a tick has microseconds, not milliseconds, to spare).

The paper gives no ``T_max``; the caller chooses it (``t_max`` is required).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from proxsuite import proxqp

__all__ = ["TensionAllocator", "closed_form_tensions"]

_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED
_INFEASIBLE = proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE
_MAX_ITER = proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED
_WARM = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
# Cold start: x from the equality-constrained problem, fresh penalty parameters.
_COLD = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS

# Weight of the effort term in the least-squares fallback, relative to the
# force-error term: small, so force error dominates, but nonzero so the answer
# is unique (D has a null space) and is the least-effort one among ties.
_FALLBACK_REG = 1e-8
# Outer proxsuite iterations before feasibility is checked explicitly. Feasible
# problems of this shape took 2-13 (N = 4, 8000 random cases); a mildly
# infeasible one spins to max_iter (~13 us per outer iteration) instead.
_PROBE_ITER = 15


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
                d = sol[a] - x[i]
                if d < 0.0 and sol[a] < lo[i]:
                    r = (lo[i] - x[i]) / d
                    if r < alpha:
                        alpha, block, side = r, i, -1
                elif d > 0.0 and sol[a] > hi[i]:
                    r = (hi[i] - x[i]) / d
                    if r < alpha:
                        alpha, block, side = r, i, 1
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
    """argmin ||M x - rhs||^2 over lo <= x <= hi (M with full column rank), by ``box_qp``."""
    h = m.T @ m
    c = m.T @ rhs
    return box_qp(h, c, lo, hi, x)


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
    """Bounded tension distribution with a fast proxsuite path and a safe fallback.

    ``solve`` never raises on bad data and never returns a value outside
    ``[t_min, t_max]``. Every call first solves the bounded least squares

        argmin ||W (D f - u)||^2 + 1e-8 min(W)^2 f^T A f / max(A),   t_min <= f <= t_max

    exactly (``bounded_lsq``: a compiled primal active-set method, a few us, tested
    against scipy's bvls); ``W = diag(row_weights)``. Its residual decides
    feasibility: ``u`` is inside the force cone of the bounded tensions iff the
    residual is ~0 (<= 1e-6 (1 + |u|_inf)). Outcomes:

    * ``last_status == "optimal"``: feasible, and proxsuite solved the QP (built once,
      warm-started, at most ``max_iter`` outer iterations). The result is clipped to
      the bounds (moves it by <= solver eps) and D f = u is verified on the returned
      f to 1e-6 (1 + |u|_inf) (typically ~1e-11).
    * ``"fallback:infeasible"``: ``u`` is outside the cone; the least-squares answer
      is returned (the tensions closest to producing ``u``; with ``row_weights`` =
      (1, 1, w < 1) the vertical error is traded first, so the horizontal force, which
      only tensions can carry, is kept). proxsuite is not asked (for some ``u`` it
      finds no infeasibility certificate and spins to ``max_iter``), so its warm
      start stays that of the last feasible problem. ``last_residual`` says how much
      force is missing.
    * ``"fallback:max_iter" | "fallback:inaccurate" | "fallback:solver_error"``: feasible
      but proxsuite did not deliver; the least-squares answer is returned (the QP
      optimum up to the 1e-8 regularization) and proxsuite is reset, so the next solve
      starts cold (a failed iterate is never used as a warm start).
    * ``"fallback:nonfinite_input"``: NaN/inf in ``directions`` or ``u``. The
      solver is not touched; the previous returned answer is held (zero-order
      hold, always within bounds), or ``clip(0, t_min, t_max)`` before any solve.

    Every fallback increments ``fallbacks``. Shape errors (a programming bug,
    not bad data) raise ``ValueError``. Directions are used as given (callers
    pass unit vectors); they are not renormalized.
    """

    def __init__(
        self,
        n: int,
        t_max: float,
        t_min: float = 0.0,
        weights=None,
        max_iter: int = 200,
        eps_abs: float = 1e-9,
        row_weights=(1.0, 1.0, 1.0),
    ):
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

        # Built once: H and the box never change; A (= D) and b (= u) are
        # updated per call. The placeholder D is replaced on the first solve,
        # which also recomputes the preconditioner for the real directions.
        qp = proxqp.dense.QP(self.n, 3, 0, box_constraints=True)
        qp.settings.eps_abs = float(eps_abs)
        qp.settings.eps_rel = 0.0
        # Outer iterations: first a probe of at most _PROBE_ITER, then (only if
        # the fallback finds u feasible) the rest of max_iter; see _qp_solve.
        self._max_iter = max(1, int(max_iter))
        self._probe_iter = min(_PROBE_ITER, self._max_iter)
        qp.settings.max_iter = self._probe_iter
        # Inner (semi-smooth Newton) loop bound instead of the library's 1500.
        qp.settings.max_iter_in = 50
        qp.settings.verbose = False
        qp.settings.initial_guess = _COLD
        d_placeholder = np.zeros((3, self.n))
        d_placeholder[2, :] = 1.0
        qp.init(
            np.diag(self.weights),
            np.zeros(self.n),
            d_placeholder,
            np.zeros(3),
            None,
            None,
            None,
            self._lo,
            self._hi,
        )
        self._qp = qp
        # proxsuite 0.8 segfaults on update() + solve() with a warm start before
        # any solve has run, so warm start is enabled only after a success.
        self._warm = False
        self._fresh = True  # first real directions not pushed yet
        self._D_bytes = None  # bytes of the D proxsuite currently holds

        # Fallback least-squares system [D; sqrt(reg A)] f ~ [u; 0].
        self._ls_M = np.zeros((3 + self.n, self.n))
        # (relative to the smallest row weight, so the effort term stays negligible)
        reg = _FALLBACK_REG * float(self._row_w.min()) ** 2
        self._ls_M[3:, :] = np.diag(np.sqrt(reg * self.weights / self.weights.max()))
        self._ls_rhs = np.zeros(3 + self.n)
        self._ls_x = np.full(self.n, self.t_min)

    # ------------------------------------------------------------------ API
    def solve(self, directions: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Tensions (N,) for directions (3, N) and total cable force u (3,)."""
        d = np.asarray(directions, dtype=float)
        u = np.asarray(u, dtype=float)
        if d.shape != (3, self.n) or u.shape != (3,):
            raise ValueError(f"expected directions (3, {self.n}) and u (3,)")
        # Cheap change/finite tests: this runs every tick (a few us matter).
        d_bytes = d.tobytes()
        changed = self._fresh or d_bytes != self._D_bytes
        u0, u1, u2 = u.tolist()
        if not math.isfinite(u0 + u1 + u2) or (changed and not np.isfinite(d).all()):
            return self._fallback_hold("nonfinite_input")
        u_scale = 1.0 + max(abs(u0), abs(u1), abs(u2))

        # Feasibility first, exactly: the bounded least squares reaches D f = u iff u is
        # inside the force cone of the bounded tensions. Outside it, its answer is the
        # fallback and proxsuite is not asked (it may find no certificate and spin).
        f_ls = self._least_squares(d, u)
        if f_ls is None:
            return self._fallback_hold("solver_error")
        r0, r1, r2 = (d @ f_ls - u).tolist()
        if max(abs(r0), abs(r1), abs(r2)) > 1e-6 * u_scale:
            return self._fallback(f_ls, "infeasible", d, u)
        try:
            f, reason = self._qp_solve(d, u, changed, d_bytes)
        except Exception:  # a solver bug must not take the control loop down
            f, reason = None, "solver_error"
        if reason is not None:
            self._reset()
            return self._fallback(f_ls, reason, d, u)
        self.last_status = "optimal"
        if not self._warm:
            self._warm = True
            self._qp.settings.initial_guess = _WARM
        self._last = f
        return f.copy()

    # ------------------------------------------------------------ internals
    def _qp_solve(self, d, u, changed, d_bytes):
        """One proxsuite solve of a feasible problem; (clipped f, None) if accepted, else (None, reason)."""
        qp = self._qp
        if changed:
            self._D_bytes = None  # unknown until proxsuite holds the new matrix
            qp.update(A=d, b=u, update_preconditioner=self._fresh)
            self._D_bytes = d_bytes
            self._fresh = False
        else:
            qp.update(b=u)
        qp.solve()
        res = qp.results
        status = res.info.status
        if status == _MAX_ITER and self._probe_iter < self._max_iter:
            # Probe budget spent on a problem known to be feasible (a feasible problem
            # needs ~2-13 outer iterations): continue from this iterate.
            qp.settings.initial_guess = _WARM
            qp.settings.max_iter = self._max_iter - self._probe_iter
            try:
                qp.solve()
            finally:
                qp.settings.max_iter = self._probe_iter
                qp.settings.initial_guess = _WARM if self._warm else _COLD
            res = qp.results
            status = res.info.status
        if status != _SOLVED:
            return None, (
                "infeasible" if status == _INFEASIBLE else "max_iter" if status == _MAX_ITER else "inaccurate"
            )
        f = np.maximum(res.x, self._lo)  # new array: res.x is a view into proxsuite
        np.minimum(f, self._hi, out=f)
        # Verify the answer we return (after the clip): D f = u. A NaN fails too.
        r0, r1, r2 = (d @ f - u).tolist()
        scale = 1.0 + float(np.abs(u).max())
        if not max(abs(r0), abs(r1), abs(r2)) <= 1e-6 * scale:
            return None, "inaccurate"
        self.last_residual = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        return f, None

    def _fallback(self, f, reason, d, u) -> np.ndarray:
        """Return the least-squares answer ``f`` as a counted fallback."""
        self.fallbacks += 1
        self.last_status = "fallback:" + reason
        r0, r1, r2 = (d @ f - u).tolist()
        self.last_residual = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        self._last = f
        return f.copy()

    def _reset(self) -> None:
        """Forget iterates and penalty parameters; next solve starts cold."""
        self._warm = False
        self._qp.settings.initial_guess = _COLD
        try:
            self._qp.cleanup()
        except Exception:
            pass

    def _least_squares(self, d: np.ndarray, u: np.ndarray):
        """Bounded least-squares fallback (see class docstring); None on failure."""
        m = self._ls_M
        m[:3, :] = d * self._row_w[:, None]
        self._ls_rhs[:3] = u * self._row_w
        x = self._ls_x  # warm start from the previous answer (any start gives the optimum)
        try:
            it = bounded_lsq(m, self._ls_rhs, self._lo, self._hi, x)
        except Exception:
            return None
        if it < 0 or not np.isfinite(x).all():
            return None
        return x.copy()

    def _fallback_hold(self, reason: str) -> np.ndarray:
        """Hold the previous answer (always finite and within bounds)."""
        self.fallbacks += 1
        self.last_status = "fallback:" + reason
        self.last_residual = math.nan
        return self._last.copy()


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
