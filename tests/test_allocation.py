"""Tension distribution QP (paper eqs. 46-48), checked against math, not snapshots."""

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize, nnls

from quadlift.control.allocation import TensionAllocator, closed_form_tensions

G = 9.81
M_P = 12.0
T_MAX = 60.0


def paper_directions(phi_deg=(25, -25, -25, 25), theta_deg=(25, 25, -25, -25)):
    ph, th = np.radians(phi_deg), np.radians(theta_deg)
    return np.vstack([np.cos(ph) * np.sin(th), -np.sin(ph), np.cos(ph) * np.cos(th)])


D0 = paper_directions()


def brute_force_qp(d, u, lo, hi, a=None):
    """Exact optimum by enumerating all 3^N bound patterns (free / at lo / at hi).

    Strictly convex QP: the optimum, with its own active set fixed, is the
    equality-only minimizer over the free tensions, so it is among the
    candidates; every candidate that is feasible is an upper bound on the cost.
    """
    n = d.shape[1]
    a = np.ones(n) if a is None else np.asarray(a, float)
    best, best_cost = None, np.inf
    for pattern in itertools.product((0, 1, 2), repeat=n):
        p = np.array(pattern)
        f = np.where(p == 1, lo, np.where(p == 2, hi, 0.0)).astype(float)
        free = p == 0
        rhs = u - d[:, ~free] @ f[~free]
        if free.any():
            dai = d[:, free] / a[free]
            lam = np.linalg.pinv(dai @ d[:, free].T) @ rhs
            f[free] = dai.T @ lam
        if np.abs(d @ f - u).max() > 1e-8 * (1 + np.abs(u).max()):
            continue
        if f.min() < lo - 1e-9 or f.max() > hi + 1e-9:
            continue
        cost = 0.5 * f @ (a * f)
        if cost < best_cost:
            best, best_cost = f, cost
    return best


def kkt_residual(d, u, f, lo, hi, a=None, tol=1e-6):
    """Residual of the KKT stationarity A f + D^T lam + mu_hi - mu_lo = 0.

    lam free (split as lam+ - lam-), mu_hi >= 0 only where f is at the upper
    bound, mu_lo >= 0 only where f is at the lower bound; nnls finds the best
    such multipliers, so a ~0 residual certifies optimality (primal feasibility
    is checked separately).
    """
    n = d.shape[1]
    a = np.ones(n) if a is None else np.asarray(a, float)
    at_hi = f >= hi - tol
    at_lo = f <= lo + tol
    eye = np.eye(n)
    cols = [d.T, -d.T, eye[:, at_hi], -eye[:, at_lo]]
    _, res = nnls(np.hstack(cols), -(a * f))
    return res


def test_closed_form_paper_formation():
    u = np.array([0.0, 0.0, M_P * G])
    f = closed_form_tensions(D0, u)
    expected = M_P * G / 4 / (np.cos(np.radians(25)) ** 2)
    np.testing.assert_allclose(f, expected, atol=1e-9)
    assert abs(f[0] - 35.83) < 5e-3


def test_equals_closed_form_when_bounds_inactive():
    alloc = TensionAllocator(4, t_max=T_MAX)
    u = np.array([0.0, 0.0, M_P * G])
    f = alloc.solve(D0, u)
    np.testing.assert_allclose(f, closed_form_tensions(D0, u), atol=1e-6)
    np.testing.assert_allclose(f, 35.83, atol=5e-3)
    assert alloc.last_status == "optimal" and alloc.fallbacks == 0


def test_weights_match_weighted_closed_form():
    w = np.array([1.0, 2.0, 0.5, 1.5])
    alloc = TensionAllocator(4, t_max=1e3, weights=w)
    u = np.array([3.0, -2.0, M_P * G])
    np.testing.assert_allclose(alloc.solve(D0, u), closed_form_tensions(D0, u, w), atol=1e-6)


def test_equality_holds_for_random_feasible_u():
    rng = np.random.default_rng(1)
    alloc = TensionAllocator(4, t_max=T_MAX)
    for _ in range(300):
        # u = D f_true with f_true strictly inside the box: feasible by construction.
        u = D0 @ rng.uniform(1.0, T_MAX - 1.0, 4)
        f = alloc.solve(D0, u)
        assert alloc.last_status == "optimal"
        np.testing.assert_allclose(D0 @ f, u, atol=1e-6)
        assert f.min() >= 0.0 and f.max() <= T_MAX
        np.testing.assert_allclose(f, brute_force_qp(D0, u, 0.0, T_MAX), atol=1e-6)
    assert alloc.fallbacks == 0


def test_changing_directions_each_call():
    rng = np.random.default_rng(2)
    alloc = TensionAllocator(4, t_max=T_MAX)
    for _ in range(100):
        d = paper_directions(
            rng.uniform(-40, 40, 4) * np.sign([1, -1, -1, 1]), rng.uniform(5, 40, 4) * np.sign([1, 1, -1, -1])
        )
        u = d @ rng.uniform(1.0, T_MAX - 1.0, 4)
        f = alloc.solve(d, u)
        assert alloc.last_status == "optimal"
        np.testing.assert_allclose(d @ f, u, atol=1e-6)
        np.testing.assert_allclose(f, brute_force_qp(d, u, 0.0, T_MAX), atol=1e-6)


def test_active_upper_bound_is_optimal():
    t_max = 45.0
    alloc = TensionAllocator(4, t_max=t_max)
    # Lateral demand loads cable 2 (leaning +x, +y): its unbounded share exceeds t_max.
    u = np.array([10.0, 8.0, M_P * G])
    assert closed_form_tensions(D0, u).max() > t_max
    f = alloc.solve(D0, u)
    assert alloc.last_status == "optimal"
    assert f.max() <= t_max and f.min() >= 0.0
    assert np.isclose(f.max(), t_max, atol=1e-6)  # the bound is active
    np.testing.assert_allclose(D0 @ f, u, atol=1e-6)
    assert kkt_residual(D0, u, f, 0.0, t_max) < 1e-6
    np.testing.assert_allclose(f, brute_force_qp(D0, u, 0.0, t_max), atol=1e-6)

    slsqp = minimize(
        lambda x: 0.5 * x @ x,
        np.full(4, t_max / 2),
        jac=lambda x: x,
        method="SLSQP",
        bounds=[(0.0, t_max)] * 4,
        constraints={"type": "eq", "fun": lambda x: D0 @ x - u, "jac": lambda x: D0},
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert slsqp.success
    np.testing.assert_allclose(f, slsqp.x, atol=1e-5)


def test_active_lower_bound_is_optimal():
    t_min = 28.0
    alloc = TensionAllocator(4, t_max=T_MAX, t_min=t_min)
    u = np.array([-10.0, -5.0, M_P * G])  # unloads cable 2 below t_min
    assert closed_form_tensions(D0, u).min() < t_min
    f = alloc.solve(D0, u)
    assert alloc.last_status == "optimal"
    assert f.min() >= t_min and np.isclose(f.min(), t_min, atol=1e-6)
    np.testing.assert_allclose(D0 @ f, u, atol=1e-6)
    assert kkt_residual(D0, u, f, t_min, T_MAX) < 1e-6
    np.testing.assert_allclose(f, brute_force_qp(D0, u, t_min, T_MAX), atol=1e-6)


def test_random_bounded_problems_kkt():
    rng = np.random.default_rng(3)
    alloc = TensionAllocator(4, t_max=40.0)
    n_active = 0
    for _ in range(200):
        u = D0 @ rng.uniform(0.0, 40.0, 4) * rng.uniform(0.6, 1.0)
        f = alloc.solve(D0, u)
        ref = brute_force_qp(D0, u, 0.0, 40.0)
        assert ref is not None and alloc.last_status == "optimal"
        np.testing.assert_allclose(f, ref, atol=1e-6)
        assert kkt_residual(D0, u, f, 0.0, 40.0) < 1e-6
        n_active += bool(np.any(f >= 40.0 - 1e-6) or np.any(f <= 1e-6))
    assert n_active > 10  # the sample did exercise active bounds


@pytest.mark.parametrize(
    "u_bad",
    [
        np.array([0.0, 0.0, -M_P * G]),  # pointing downwards: cables cannot push
        np.array([0.0, 0.0, 1e4]),  # far beyond 4 * t_max
        np.array([500.0, 0.0, M_P * G]),  # too much lateral force
        np.array([0.0, 0.0, 1e12]),
    ],
)
def test_infeasible_falls_back_within_bounds_then_recovers(u_bad):
    alloc = TensionAllocator(4, t_max=T_MAX)
    u_ok = np.array([1.0, -2.0, M_P * G])
    f_ok = alloc.solve(D0, u_ok)
    assert alloc.last_status == "optimal"

    f = alloc.solve(D0, u_bad)
    assert alloc.fallbacks == 1 and alloc.last_status.startswith("fallback:")
    assert np.all(np.isfinite(f)) and f.min() >= 0.0 and f.max() <= T_MAX
    # Documented fallback: bounded least squares; compare with an independent solver.
    ls = minimize(
        lambda x: 0.5 * np.sum((D0 @ x - u_bad) ** 2),
        np.full(4, T_MAX / 2),
        jac=lambda x: D0.T @ (D0 @ x - u_bad),
        method="L-BFGS-B",
        bounds=[(0.0, T_MAX)] * 4,
        options={"ftol": 1e-15, "gtol": 1e-12},
    )
    assert np.linalg.norm(D0 @ f - u_bad) <= np.linalg.norm(D0 @ ls.x - u_bad) * (1 + 1e-6) + 1e-6
    assert np.isclose(alloc.last_residual, np.linalg.norm(D0 @ f - u_bad))

    # No poisoned warm start: the next feasible solve is optimal again.
    f2 = alloc.solve(D0, u_ok)
    assert alloc.last_status == "optimal" and alloc.fallbacks == 1
    np.testing.assert_allclose(f2, f_ok, atol=1e-6)
    for _ in range(5):
        alloc.solve(D0, u_bad)
        np.testing.assert_allclose(alloc.solve(D0, u_ok), f_ok, atol=1e-6)
        assert alloc.last_status == "optimal"
    assert alloc.fallbacks == 6


def test_downward_u_gives_zero_tensions():
    # Least squares with f >= 0 and every cable pulling up: the best is all slack.
    alloc = TensionAllocator(4, t_max=T_MAX)
    f = alloc.solve(D0, np.array([0.0, 0.0, -50.0]))
    np.testing.assert_allclose(f, 0.0, atol=1e-9)


def test_fallback_is_qp_optimum_on_the_boundary_of_feasibility():
    # u just outside the cone: the least-squares answer saturates the bounds.
    alloc = TensionAllocator(4, t_max=T_MAX)
    u = np.array([0.0, 0.0, 4 * T_MAX * D0[2, 0] * 1.01])
    f = alloc.solve(D0, u)
    assert alloc.last_status.startswith("fallback:")
    np.testing.assert_allclose(f, T_MAX, atol=1e-6)


@pytest.mark.parametrize("bad", ["u_nan", "u_inf", "d_nan"])
def test_nonfinite_input_holds_previous_answer(bad):
    alloc = TensionAllocator(4, t_max=T_MAX)
    u_ok = np.array([0.0, 0.0, M_P * G])
    # Before any good solve the held answer is clip(0) = t_min.
    f0 = alloc.solve(D0, np.array([np.nan, 0.0, 0.0]))
    np.testing.assert_array_equal(f0, np.zeros(4))
    f_ok = alloc.solve(D0, u_ok)

    u, d = u_ok.copy(), D0.copy()
    if bad == "u_nan":
        u[1] = np.nan
    elif bad == "u_inf":
        u[2] = np.inf
    else:
        d[0, 2] = np.nan
    f = alloc.solve(d, u)
    assert alloc.last_status == "fallback:nonfinite_input"
    assert alloc.fallbacks == 2
    np.testing.assert_array_equal(f, f_ok)
    np.testing.assert_allclose(alloc.solve(D0, u_ok), f_ok, atol=1e-9)
    assert alloc.last_status == "optimal"


def test_nonfinite_holds_previous_returned_answer_with_t_min():
    alloc = TensionAllocator(4, t_max=T_MAX, t_min=5.0)
    f = alloc.solve(D0, np.array([np.nan] * 3))
    np.testing.assert_array_equal(f, np.full(4, 5.0))


def test_rank_deficient_directions_do_not_raise():
    alloc = TensionAllocator(4, t_max=T_MAX)
    d = np.zeros((3, 4))
    d[2] = 1.0  # all cables vertical: no lateral force possible
    f = alloc.solve(d, np.array([0.0, 0.0, 100.0]))
    assert f.min() >= 0.0 and f.max() <= T_MAX
    np.testing.assert_allclose(d @ f, [0.0, 0.0, 100.0], atol=1e-6)
    np.testing.assert_allclose(f, 25.0, atol=1e-6)  # least-norm split
    f = alloc.solve(d, np.array([10.0, 0.0, 100.0]))  # infeasible: lateral demand
    assert alloc.last_status.startswith("fallback:")
    assert f.min() >= 0.0 and f.max() <= T_MAX
    np.testing.assert_allclose(f, 25.0, atol=1e-4)


def test_returned_array_is_a_copy():
    alloc = TensionAllocator(4, t_max=T_MAX)
    u = np.array([0.0, 0.0, M_P * G])
    f = alloc.solve(D0, u)
    f[:] = -1.0
    assert alloc.solve(D0, np.array([0.0, 0.0, np.nan])).min() > 0.0


def test_shape_errors_raise():
    alloc = TensionAllocator(4, t_max=T_MAX)
    with pytest.raises(ValueError, match=r"^expected directions \(3, 4\) and u \(3,\)$"):
        alloc.solve(D0[:, :3], np.zeros(3))
    with pytest.raises(ValueError, match="^need finite t_min < t_max$"):
        TensionAllocator(4, t_max=1.0, t_min=2.0)
    with pytest.raises(ValueError, match="^weights must be finite and positive$"):
        TensionAllocator(4, t_max=1.0, weights=[1, 1, 0, 1])


def test_mildly_infeasible_without_certificate_is_detected():
    # A request just outside the cone (proxsuite finds no infeasibility certificate here and
    # spins to max_iter): the exact least squares says infeasible; the next feasible request
    # is solved to its optimum again.
    alloc = TensionAllocator(4, t_max=T_MAX, t_min=20.0)
    u = np.array([-30.0, 0.0, M_P * G])
    assert brute_force_qp(D0, u, 20.0, T_MAX) is None
    f = alloc.solve(D0, u)
    assert alloc.last_status == "fallback:infeasible" and alloc.fallbacks == 1
    assert f.min() >= 20.0 and f.max() <= T_MAX
    np.testing.assert_allclose(
        alloc.solve(D0, np.array([-10.0, 0.0, M_P * G])),
        closed_form_tensions(D0, np.array([-10.0, 0.0, M_P * G])),
        atol=1e-6,
    )
    assert alloc.last_status == "optimal"


def test_compiled_qp_equals_proxsuite_on_random_problems():
    # The hot path's exact active-set QP against an independent solver (proxsuite through
    # qpsolvers), on random feasible problems of 3-8 cables with weights and both bounds.
    from qpsolvers import solve_qp

    rng = np.random.default_rng(11)
    solved = 0
    while solved < 1500:
        trial = solved
        n = int(rng.integers(3, 9))
        d = rng.normal(size=(3, n))
        d[2] = np.abs(d[2]) + 0.3  # cables that pull up, as in a formation
        d /= np.linalg.norm(d, axis=0)
        if np.linalg.svd(d, compute_uv=False)[-1] < 0.05:
            continue  # nearly coplanar cables: the regularized least squares misjudges them
        a = rng.uniform(0.5, 2.0, n) if trial % 3 == 0 else np.ones(n)
        lo = rng.choice([0.0, 5.0])
        hi = lo + rng.uniform(20.0, 80.0)
        u = d @ rng.uniform(lo, hi, n)  # feasible by construction, often with bounds active
        alloc = TensionAllocator(n, t_max=hi, t_min=lo, weights=a)
        f = alloc.solve(d, u)
        ref = solve_qp(np.diag(a), np.zeros(n), A=d, b=u, lb=np.full(n, lo), ub=np.full(n, hi),
                       solver="proxqp", eps_abs=1e-10, eps_rel=0.0)
        assert ref is not None, trial
        assert alloc.last_status == "optimal", (trial, alloc.last_status)
        solved += 1
        assert f.min() >= lo and f.max() <= hi
        np.testing.assert_allclose(d @ f, u, atol=1e-8 * (1 + np.abs(u).max()))
        # the same optimum: no lower cost than the reference, and the same tensions
        assert 0.5 * f @ (a * f) <= 0.5 * ref @ (a * ref) * (1 + 1e-7) + 1e-7, trial
        np.testing.assert_allclose(f, ref, atol=1e-5 * (1 + np.abs(ref).max()))


def test_compiled_qp_meets_kkt_with_active_bounds():
    # Requests that push tensions against both bounds: the answer satisfies the optimality
    # conditions (nnls-certified multipliers), not only feasibility.
    alloc = TensionAllocator(4, t_max=32.0, t_min=8.0)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(400):
        u = D0 @ rng.uniform(8.0, 32.0, 4) + rng.normal(scale=3.0, size=3)
        f = alloc.solve(D0, u)
        if alloc.last_status != "optimal":
            continue
        checked += 1
        assert kkt_residual(D0, u, f, 8.0, 32.0) < 1e-6
    assert checked > 200


def test_accepts_strided_and_list_inputs():
    alloc = TensionAllocator(4, t_max=T_MAX)
    big = np.zeros((3, 8))
    big[:, ::2] = D0
    f = alloc.solve(big[:, ::2], [0.0, 0.0, M_P * G])
    assert alloc.last_status == "optimal"
    np.testing.assert_allclose(f, closed_form_tensions(D0, [0.0, 0.0, M_P * G]), atol=1e-6)


def test_compiled_bounded_least_squares_equals_bvls_on_random_problems():
    # The fallback's exact solver against an independent one (scipy's bvls), on random
    # problems of 3-6 cables, feasible and not, with and without a vertical row weight.
    from scipy.optimize import lsq_linear

    from quadlift.control.allocation import bounded_lsq

    rng = np.random.default_rng(7)
    for trial in range(3000):
        n = int(rng.integers(3, 7))
        d = rng.normal(size=(3, n))
        if trial % 2:
            d[2] = np.abs(d[2]) + 0.3  # cables that pull up, as in the formation
        d /= np.linalg.norm(d, axis=0)
        u = rng.normal(size=3) * rng.choice([1.0, 30.0, 300.0])
        lo = np.full(n, rng.choice([0.0, 5.0]))
        hi = lo + rng.uniform(5.0, 200.0)
        w = np.array([1.0, 1.0, rng.choice([1.0, 0.02])])
        m = np.vstack([d * w[:, None], 1e-4 * np.eye(n)])
        rhs = np.concatenate([u * w, np.zeros(n)])
        x = np.clip(rng.uniform(-50.0, 250.0, n), lo, hi)  # any start
        assert bounded_lsq(m, rhs, lo, hi, x) > 0
        ref = lsq_linear(m, rhs, bounds=(lo, hi), method="bvls", tol=1e-14).x
        cost, cost_ref = np.sum((m @ x - rhs) ** 2), np.sum((m @ ref - rhs) ** 2)
        assert x.min() >= lo[0] and x.max() <= hi[0]
        assert cost <= cost_ref * (1 + 1e-9) + 1e-9, trial
        np.testing.assert_allclose(x, ref, atol=1e-5 * (1 + np.abs(ref).max()))


def test_vertical_row_weight_keeps_the_horizontal_force_when_infeasible():
    # Downward request (the payload after the drop with +50 % quadrotor masses): plain least
    # squares trades the horizontal force for the impossible vertical one; the weighted
    # fallback keeps the horizontal part, which only tensions can carry.
    u = np.array([8.0, -5.0, -60.0])
    plain = TensionAllocator(4, t_max=T_MAX, t_min=5.0)
    weighted = TensionAllocator(4, t_max=T_MAX, t_min=5.0, row_weights=(1.0, 1.0, 0.02))
    fp, fw = plain.solve(D0, u), weighted.solve(D0, u)
    assert plain.last_status == weighted.last_status == "fallback:infeasible"
    err_p, err_w = D0 @ fp - u, D0 @ fw - u
    h_w, h_p = np.linalg.norm(err_w[:2]), np.linalg.norm(err_p[:2])
    assert h_w < 0.02 * np.linalg.norm(u[:2]) and h_w < 0.1 * h_p
    assert fw.min() >= 5.0 - 1e-12
    # feasible requests are unaffected by the weights: still the QP optimum
    u_ok = np.array([3.0, -2.0, M_P * G])
    np.testing.assert_allclose(weighted.solve(D0, u_ok), brute_force_qp(D0, u_ok, 5.0, T_MAX), atol=1e-6)
    assert weighted.last_status == "optimal"
    with pytest.raises(ValueError, match="^row_weights must be finite and positive$"):
        TensionAllocator(4, t_max=T_MAX, row_weights=(1.0, 1.0, 0.0))
