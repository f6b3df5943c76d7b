"""How close a physics step is to RK4's stability limit, from the linearised plant.

The stiff cables (100 kN/m) make the plant's fastest modes fast; fixed-step RK4
is stable while every lambda*dt of the Jacobian lies inside its stability region
|1 + z + z^2/2 + z^3/6 + z^4/24| <= 1. The margin is the factor by which dt could
grow before the first mode leaves the region.
"""

import numpy as np
from quadlift.sim.simulator import Plant


def _rk4_gain(z: np.ndarray) -> np.ndarray:
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def jacobian(plant: Plant, h: float = 1e-7) -> np.ndarray:
    """Central-difference Jacobian of f(x) at the plant's state (rotor commands held)."""
    x0 = plant.x.copy()
    nx = x0.size
    jac = np.zeros((nx, nx))
    for j in range(nx):
        step = h * max(1.0, abs(x0[j]))
        plant.x[:] = x0
        plant.x[j] += step
        fp = plant.derivative()
        plant.x[:] = x0
        plant.x[j] -= step
        fm = plant.derivative()
        jac[:, j] = (fp - fm) / (2 * step)
    plant.x[:] = x0
    return jac


def rk4_margin(plant: Plant, dt: float | None = None) -> tuple[float, complex]:
    """(margin, limiting eigenvalue): the largest s with s*dt still stable, and its mode.

    Only decaying modes (Re lambda < 0) count: the open-loop hover is physically
    unstable (a tilted quadrotor with held rotors falls away), and no integrator
    should damp that; what matters is that decaying modes do not blow up numerically.
    """
    dt = plant.dt if dt is None else dt
    lam = np.linalg.eigvals(jacobian(plant))
    lam = lam[lam.real < -1e-6]
    lo, hi = 0.0, 64.0
    for _ in range(60):
        s = 0.5 * (lo + hi)
        if np.all(_rk4_gain(s * dt * lam) <= 1.0 + 1e-12):
            lo = s
        else:
            hi = s
    limiting = lam[np.argmax(_rk4_gain(hi * dt * lam))]
    return lo, complex(limiting)
