"""``Plant``: the stateful Python face of the compiled kernels (one simulated world)."""

import numpy as np
from quadlift.sim import plant as k
from quadlift.sim.contact import contact_wrenches
from quadlift.sim.layout import POS, ROTORS, quad_offset
from quadlift.sim.model import PlantModel
from quadlift.sim.wind import GustField, build_gusts


def calm(n: int) -> GustField:
    """A gust field with no gusts (for tests and wind-off missions)."""
    return build_gusts(n, 0.0, 0, 0.0, 0.0, 0.0, 0.0, (1.0, 1.0), (1.0, 1.0), enabled=False)


class Plant:
    """State, clock, rotor commands and slack bookkeeping of one simulated world.

    Time is ``step * dt``; rotor commands are held between calls to ``advance``.
    """

    def __init__(self, model: PlantModel, x0: np.ndarray, dt: float, gusts: GustField | None = None,
                 wcmd: np.ndarray | None = None):
        self.model = model.copy()
        self.x = np.array(x0, dtype=float)
        self.dt = float(dt)
        self.step = 0
        self.gusts = gusts if gusts is not None else calm(model.n)
        self._gust_ptr = self.gusts.new_pointer()
        self._ev_ptr = np.zeros(1, dtype=np.int64)
        n = model.n
        self.wcmd = np.zeros((n, 4)) if wcmd is None else np.array(wcmd, dtype=float)
        self._work = k.new_work(n)
        self._dist = np.zeros((n + 1, 6))
        self.tension = np.zeros(n)
        self._taut = np.ones(n, dtype=np.bool_)
        self.slack_events = np.zeros(n, dtype=np.int64)
        self.slack_steps = np.zeros(n, dtype=np.int64)
        # ground contact state: anchors, which points touch, their approach speeds, the wrench,
        # each body's hardest touch
        self.contact_impact = np.zeros(n + 1)
        self._z_index = np.array([POS + 2] + [quad_offset(i) + POS + 2 for i in range(n)])
        self._crashed = np.zeros(n + 1, dtype=np.bool_)
        m = self.model
        self._contact = (m.ground, m.contact_pts, m.contact_n, m.contact_radius, m.contact_k,
                         m.contact_c, np.zeros((n + 1, 8, 3)), np.zeros((n + 1, 8), dtype=np.bool_),
                         np.full((n + 1, 8), np.nan), np.zeros((n + 1, 6)), self.contact_impact)

    @property
    def t(self) -> float:
        return self.step * self.dt

    def cut_cable(self, i: int) -> None:
        """Cable i parts: its rest length becomes infinite, so it never pulls again."""
        self.model.cables[i, 5] = np.inf

    @property
    def n(self) -> int:
        return self.model.n

    def rotor_speeds(self) -> np.ndarray:
        return np.array([self.x[quad_offset(i) + ROTORS:quad_offset(i) + ROTORS + 4]
                         for i in range(self.n)])

    @property
    def world(self) -> tuple:
        """Everything the compiled step needs besides the state, as one tuple (arrays shared)."""
        m = self.model
        return (m.payload, m.quads, m.cables, m.gravity, self.gusts.kernel_args, self._gust_ptr,
                m.events, self._ev_ptr, self._work, self._dist, self.tension, self._taut,
                self.slack_events, self.slack_steps, self._contact)

    def advance(self, n_steps: int = 1) -> None:
        """Integrate n_steps with the current rotor commands held."""
        self.step = k.advance(self.x, self.step, n_steps, self.dt, self.wcmd, self.world)

    def new_crashes(self, floor: float) -> list[dict]:
        """Bodies that crashed since the last call, each once: with a ground, one that met it
        faster than the crash speed (``[ground] crash_speed_m_s``); without one, a body below
        ``floor`` (the paper's scenario starts its payload at z = 0 in free air, so there the
        floor is ``[safety] altitude_floor_m``). Rows: body, index (0 the payload, i vehicle i),
        t_s, z_m, speed_m_s (None without a ground)."""
        m = self.model
        on = m.ground[0] != 0.0
        if on:
            hit = self.contact_impact > m.crash_speed
        else:
            hit = self.x[self._z_index] < floor
        if not hit.any():
            return []
        out = []
        for j in np.flatnonzero(hit & ~self._crashed).tolist():
            self._crashed[j] = True
            out.append({"body": "payload" if j == 0 else f"vehicle {j}", "index": j, "t_s": self.t,
                        "z_m": float(self.x[self._z_index[j]]),
                        "speed_m_s": float(self.contact_impact[j]) if on else None,
                        # a vehicle whose cable was let go (released by its station, or cut)
                        "released": bool(j > 0 and np.isinf(m.cables[j - 1, 5]))})
        return out

    def contact_wrench(self) -> np.ndarray:
        """(N + 1, 6) the ground's force (world) and moment (body) on each body now (row 0 the
        payload); zero in the air or without a ground."""
        wrench = np.zeros((self.n + 1, 6))
        contact_wrenches(self.x, *self._contact[:8], wrench)
        return wrench

    def derivative(self) -> np.ndarray:
        """f(x) at the current state (gusts as at the current time), for analysis and tests."""
        dx = np.zeros_like(self.x)
        dist = np.zeros_like(self._dist)
        g = self.gusts
        k.gust_eval(self.t, *g.kernel_args, g.new_pointer(), dist)
        m = self.model
        k.derivative(self.x, self.wcmd, dist, m.payload, m.quads, m.cables, m.gravity, dx,
                     self.tension, self.contact_wrench())
        return dx
