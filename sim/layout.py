"""Flat state-vector and parameter-array layout shared by the compiled kernels.

The plant state is one float64 vector so the RK4 kernel can work without
allocation: the payload first, then each quadrotor with its four rotor speeds.
Quaternions are scalar-first (w, x, y, z) and rotate body -> inertial (ENU).
"""

# per-body block: position (3), velocity (3), quaternion (4), body rate (3)
POS, VEL, QUAT, RATE = 0, 3, 6, 10
BODY = 13
ROTORS = 13  # offset of the 4 rotor speeds inside a quadrotor block
QUAD = BODY + 4

# payload parameter row: mass, inertia diagonal
P_MASS, P_JX, P_JY, P_JZ = 0, 1, 2, 3
PAYLOAD_PARAMS = 4

# quadrotor parameter row
(Q_MASS, Q_JX, Q_JY, Q_JZ, Q_ARM, Q_CT, Q_CD, Q_TAU, Q_WMIN, Q_WMAX) = range(10)
QUAD_PARAMS = 10

# cable parameter row: attachment point in payload body frame, stiffness, damping, rest length
(C_BX, C_BY, C_BZ, C_K, C_C, C_L0) = range(6)
CABLE_PARAMS = 6


def state_size(n: int) -> int:
    """Length of the state vector for ``n`` quadrotors."""
    return BODY + QUAD * n


def quad_offset(i: int) -> int:
    """Index of quadrotor ``i``'s block in the state vector."""
    return BODY + QUAD * i
