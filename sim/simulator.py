"""``Plant``: the stateful Python face of the compiled kernels (one simulated world)."""

import numpy as np
from quadlift.sim import plant as k
from quadlift.sim.layout import ROTORS, quad_offset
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

    @property
    def t(self) -> float:
        return self.step * self.dt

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
                self.slack_events, self.slack_steps)

    def advance(self, n_steps: int = 1) -> None:
        """Integrate n_steps with the current rotor commands held."""
        self.step = k.advance(self.x, self.step, n_steps, self.dt, self.wcmd, self.world)

    def derivative(self) -> np.ndarray:
        """f(x) at the current state (gusts as at the current time), for analysis and tests."""
        dx = np.zeros_like(self.x)
        dist = np.zeros_like(self._dist)
        g = self.gusts
        k.gust_eval(self.t, *g.kernel_args, g.new_pointer(), dist)
        m = self.model
        k.derivative(self.x, self.wcmd, dist, m.payload, m.quads, m.cables, m.gravity, dx,
                     self.tension)
        return dx
