"""The envelope's compiled geometry against the plain numpy formula, and a hanging cable."""

import numpy as np

from quadlift.envelope import lowest_and_steepest
from quadlift.geometry import quat_to_matrix


def test_matches_the_numpy_formula_on_random_states():
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        b, p, quad = rng.normal(size=(4, 3)), rng.normal(size=3), 3.0 * rng.normal(size=(4, 3))
        cable = quad - (p + b @ quat_to_matrix(q).T)
        cos = cable[:, 2] / np.linalg.norm(cable, axis=1)
        low, low_z, steep, c = lowest_and_steepest(quad, p, q, b)
        assert (low, low_z, steep) == (int(np.argmin(quad[:, 2])), quad[:, 2].min(), int(np.argmin(cos)))
        assert abs(c - cos.min()) < 1e-12


def test_vertical_cables_and_a_tilted_one():
    b = np.array([[0.5, 0.5, 0.5], [-0.5, 0.5, 0.5], [-0.5, -0.5, 0.5], [0.5, -0.5, 0.5]])
    p, q = np.array([1.0, 2.0, 3.0]), np.array([1.0, 0.0, 0.0, 0.0])
    quad = p + b + [0.0, 0.0, 2.0]
    quad[2] += [2.0, 0.0, 0.0]  # cable 3: 2 m up, 2 m across = 45 deg
    low, low_z, steep, c = lowest_and_steepest(quad, p, q, b)
    assert steep == 2 and abs(c - np.cos(np.pi / 4)) < 1e-12
    assert low_z == 5.5
