"""The generic adaptive sliding-mode law (docs/MODEL.md section 4, Theorem 1, Remarks 5-6).

For M x'' = u + b + ..., with e = x_d - x and s = e' + lam e:
    u = M^ (x_d'' + lam e' + k^ s + q^ sat(s)) - b^
    q^' = G_q |s| sign(|s| - eps),   k^' = G_k s^2 sign(|s| - eps)

This module computes the bracket (a commanded acceleration) and integrates the
gains; each loop multiplies by its own nominal M^ and adds its own b^.

Our additions, each a named parameter (docs/DEVIATIONS.md):
- caps q_max, k_max (projection): the floor of Remark 5 keeps gains from falling
  below their initial values; nothing in the paper stops them from rising past
  what the 50 ms rotor lag tolerates (docs/DEVIATIONS.md, finding 3).
- conditional adaptation (anti-windup): while the loop's actuator is saturated,
  gains may fall but not rise, since a larger gain cannot buy more force.
- an adaptive bias b^ (``tau_b`` > 0; 0 = off, the paper's law): an acceleration
  added to the bracket that learns the mean of the robust term,
      b^' = (k^ sat_mu(s) + q^ sat(s)) / tau_b     (s clipped to the boundary layer),
  |b^| <= b_max. A constant force error (the 50 % nominal-mass error in the gravity
  compensation, the quadrotors' mass error reaching the payload through the cables)
  otherwise has to be carried by q^ sat(s) alone, which needs q^ ~ mu * error / eps
  (a very stiff loop that chatters against the rotor lag); with b^ carrying the
  mean, q^ and k^ only handle what changes. Outside the boundary layer it goes on
  learning at the rate it has at the layer's edge: it neither winds up on a large error
  nor loses what it knows. (It used to unwind toward zero there: a formation change at
  take-over pushed both loops out of their layers for 2 s, the vertical bias that held
  the 50 % weight error unwound from 9.8 to 7.4 m/s^2, and the payload then sank 3 m
  under a weight no longer compensated, the bias locked out of relearning until the
  error was back within mu / lam = 0.22 m; docs/DEVIATIONS.md, "Robust on missions it
  has never seen".) Integrating the robust term rather than s itself gives the bias
  the same time constant tau_b whatever q^ has adapted to.

- feedforward mass adaptation of the payload loop (``adapt_feedforward_mass``; the
  mission's ``controller.feedforward_mass_tau_s`` > 0): see that function.

Baselines share the same code (``mode``):
- ASM: the law as above.
- SM: the same law with adaptation frozen at q^(0), k^(0).
- FL: feedback linearisation, u = M^ (x_d'' + lam e' + k^(0) s) - b^: the switching
  term and all adaptation removed, leaving a computed-torque PD with poles -lam, -k(0).

Parameter rows (``par``, shape (11, 3)): lam, gamma_q, gamma_k, eps, mu, q0, k0, q_max, k_max,
tau_b, b_max. Gain state (``gains``, shape (2, 3)): q^, k^; bias state (``bias``, (3,)): b^.
"""

import numpy as np
from numba import njit

ASM, SM, FL = 0, 1, 2
MODES = {"asm": ASM, "sm": SM, "fl": FL}
LAM, GQ, GK, EPS, MU, Q0, K0, QMAX, KMAX, TAUB, BMAX = range(11)


def law_params(gains) -> np.ndarray:
    """(11, 3) parameter array from a mission ``LoopGains``."""
    return np.array(
        [gains.lam, gains.gamma_q, gains.gamma_k, gains.epsilon, gains.mu, gains.q0, gains.k0,
         gains.q_max, gains.k_max, gains.tau_b, gains.b_max],
        dtype=float,
    )


def initial_gains(par: np.ndarray) -> np.ndarray:
    """(2, 3) gain state at q^(0), k^(0)."""
    return np.vstack([par[Q0], par[K0]]).copy()


@njit(cache=True)
def sat(s, mu):
    """Boundary-layer switching function of Remark 6."""
    if s >= mu:
        return 1.0
    if s <= -mu:
        return -1.0
    return s / mu


@njit(cache=True)
def bracket(j, e, ed, acc_d, par, gains, mode, q_scale):
    """Axis j of x_d'' + lam e' + k^ s + q_scale q^ sat(s); returns (value, s)."""
    s = ed + par[LAM, j] * e
    v = acc_d + par[LAM, j] * ed + gains[1, j] * s
    if mode != FL:
        v += q_scale * gains[0, j] * sat(s, par[MU, j])
    return v, s


RHO_MIN, RHO_MAX = 0.1, 10.0  # the bounds of the learnt true-over-nominal weight (weight_ratio)


@njit(cache=True)
def weight_ratio(g, par, bias_z, mode):
    """The true-over-nominal weight a loop's vertical bias has learnt: m^ (g + b^_z) = m g, so
    rho = (g + b^_z) / g (1 without a bias, and for the baselines), within [RHO_MIN, RHO_MAX]."""
    if mode != ASM or par[TAUB, 2] <= 0.0:
        return 1.0
    return min(max((g + bias_z) / g, RHO_MIN), RHO_MAX)


@njit(cache=True)
def adapt(j, s, par, gains, dt, mode, may_rise):
    """Integrate axis j's gains over dt (explicit Euler); floor at the initial gains, cap at the maxima."""
    if mode != ASM:
        return
    a = abs(s)
    sg = 1.0 if a > par[EPS, j] else -1.0
    dq = par[GQ, j] * a * sg * dt
    dk = par[GK, j] * s * s * sg * dt
    if not may_rise:
        dq = min(dq, 0.0)
        dk = min(dk, 0.0)
    gains[0, j] = min(max(gains[0, j] + dq, par[Q0, j]), par[QMAX, j])
    gains[1, j] = min(max(gains[1, j] + dk, par[K0, j]), par[KMAX, j])


@njit(cache=True)
def adapt_bias(j, s, par, gains, bias, dt, mode, may_rise):
    """Integrate axis j's adaptive bias over dt: b^' = (k^ sat_mu(s) + q^ sat(s)) / tau_b.

    ASM only, and only with ``tau_b`` > 0. The integrand is the robust term with s clipped to
    the boundary layer (``sat_mu(s)`` = s within [-mu, mu]): outside the layer the bias goes on
    learning, at most at the rate it has at the layer's edge, so a large error (the start-up
    climb) cannot wind it up. While the actuator is saturated (``may_rise`` False) |b^| may
    shrink but not grow. |b^| <= b_max.
    """
    tau = par[TAUB, j]
    if mode != ASM or tau <= 0.0:
        return
    mu = par[MU, j]
    d = (gains[1, j] * min(max(s, -mu), mu) + gains[0, j] * sat(s, mu)) / tau * dt
    b = bias[j]
    if not may_rise and d * b >= 0.0:
        return
    cap = par[BMAX, j]
    bias[j] = min(max(b + d, -cap), cap)


# Feedforward mass adaptation (payload loop): normalising acceleration (about the paper
# trajectory's peak reference acceleration, 0.47 m/s^2) and the bounds of the ratio.
FF_ACC_N = 0.5
FF_THETA_MIN, FF_THETA_MAX = -3.0, 3.0


@njit(cache=True)
def adapt_feedforward_mass(ref_a, s, par, gains, theta, m_hat, tau, dt, mode, may_rise, u_out):
    """Add the learned feedforward m^ theta r_d'' (x, y) to ``u_out``, then adapt theta (ASM only).

    The payload loop's horizontal force moves the payload *and* the quadrotors held in
    formation around it, whose true mass the ground station does not know (nominal masses
    off by 50 %, the payload dropped): its feedforward m^ r_d'' is wrong by a fixed ratio
    that the robust term then has to supply in phase with r_d''. theta is that ratio,
    learned by the gradient law (Slotine-Li, regressor r_d'')

        theta' = sum_j r_dj'' (k^_j s_j + q^_j sat(s_j)) / (tau a_n^2),  j = x, y, |s_j| < mu_j,

    a_n = ``FF_ACC_N``; held while the actuators are saturated (``may_rise`` False);
    theta in [FF_THETA_MIN, FF_THETA_MAX]. Unlike a bias it integrates only the part of
    the robust term correlated with the reference acceleration, so zero-mean gusts
    (1-4 s) average out instead of being learned and then released when they end.
    """
    th = theta[0]
    u_out[0] += m_hat * th * ref_a[0]
    u_out[1] += m_hat * th * ref_a[1]
    if mode != ASM or tau <= 0.0 or not may_rise:
        return
    r = 0.0
    for j in range(2):
        mu = par[MU, j]
        if abs(s[j]) < mu:
            r += ref_a[j] * (gains[1, j] * s[j] + gains[0, j] * s[j] / mu)
    th += r * dt / (tau * FF_ACC_N * FF_ACC_N)
    theta[0] = min(max(th, FF_THETA_MIN), FF_THETA_MAX)
