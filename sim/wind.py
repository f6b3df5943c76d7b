"""Seeded wind gusts: a train of discrete 1-cosine gusts on every force/moment channel.

The paper used MATLAB's wind-gust block (the discrete "1 - cosine" shape) within
bounds per body and axis, without giving the sequence. Here each of the 6 channels
of every body (force xyz in the inertial frame, moment xyz in the body frame)
carries its own train: gaps and durations uniform in the mission's ranges, peak
amplitude uniform in [-bound, +bound]. Gusts on one channel never overlap, so
every channel stays within its bound; the whole field is a pure function of the
seed. Each channel draws from its own random stream (spawned from the seed), so a
longer horizon only appends gusts: the SITL's hour-long field starts exactly like
the in-process run's 100 s one. Precomputed, then sampled in the kernel.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GustField:
    start: np.ndarray  # (channels, K) gust start times, s
    duration: np.ndarray  # (channels, K) gust durations, s
    amplitude: np.ndarray  # (channels, K) peak values, N or N m
    count: np.ndarray  # (channels,) gusts used per channel
    bounds: np.ndarray  # (channels,) the bound of each channel

    @property
    def kernel_args(self) -> tuple:
        return (self.start, self.duration, self.amplitude, self.count)

    def new_pointer(self) -> np.ndarray:
        """Per-channel cursor used by the kernel; one per independent time line."""
        return np.zeros(self.count.shape[0], dtype=np.int64)

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Values of every channel at times t (vectorised, for tests, plots and views):
        (len(t), channels). Only the gust slots that overlap [min t, max t] are evaluated (a
        live view samples an hour-long field 0.1 s at a time: 32 ms a call without this)."""
        t = np.asarray(t, dtype=float)
        used = np.arange(self.start.shape[1])[None, :] < self.count[:, None]
        near = used & (self.start <= t.max()) & (self.start + self.duration > t.min()) if t.size else used
        cols = np.flatnonzero(near.any(axis=0))
        start, duration, amplitude = self.start[:, cols], self.duration[:, cols], self.amplitude[:, cols]
        phase = (t[:, None, None] - start[None]) / duration[None]
        active = (phase >= 0.0) & (phase < 1.0) & near[:, cols][None]
        with np.errstate(invalid="ignore"):  # unused slots start at +inf: their phase is -inf
            shape = 0.5 * amplitude[None] * (1.0 - np.cos(2.0 * np.pi * phase))
        return np.where(active, shape, 0.0).sum(axis=2)


def build_gusts(
    n_quads: int,
    duration_s: float,
    seed: int,
    quad_force_n: float,
    payload_force_n: float,
    quad_moment_nm: float,
    payload_moment_nm: float,
    gust_duration_s: tuple[float, float],
    gust_gap_s: tuple[float, float],
    enabled: bool = True,
) -> GustField:
    """Draw the gust trains for a payload and ``n_quads`` quadrotors."""
    bounds = np.empty(6 * (n_quads + 1))
    bounds[0:3], bounds[3:6] = payload_force_n, payload_moment_nm
    for i in range(1, n_quads + 1):
        bounds[6 * i : 6 * i + 3], bounds[6 * i + 3 : 6 * i + 6] = quad_force_n, quad_moment_nm
    streams = np.random.SeedSequence(seed).spawn(bounds.size)
    trains = []
    for c in range(bounds.size):
        rng = np.random.default_rng(streams[c])
        t = rng.uniform(*gust_gap_s) if enabled else np.inf
        train = []
        while t < duration_s:
            d = rng.uniform(*gust_duration_s)
            train.append((t, d, rng.uniform(-bounds[c], bounds[c])))
            t += d + rng.uniform(*gust_gap_s)
        trains.append(train)
    k = max(1, max(len(tr) for tr in trains))
    start = np.full((bounds.size, k), np.inf)
    dur = np.ones((bounds.size, k))
    amp = np.zeros((bounds.size, k))
    for c, train in enumerate(trains):
        for j, (t0, d, a) in enumerate(train):
            start[c, j], dur[c, j], amp[c, j] = t0, d, a
    count = np.array([len(tr) for tr in trains], dtype=np.int64)
    return GustField(start, dur, amp, count, bounds)


def gusts_for(mission, duration_s: float | None = None) -> GustField:
    """The mission's gust field (its [wind] table), over its duration unless told otherwise,
    with the gusts its [[faults]] schedule (``with_gusts``)."""
    w = mission.wind
    field = build_gusts(
        mission.vehicle_count,
        mission.duration_s if duration_s is None else duration_s,
        w.seed,
        w.quad_force_n,
        w.payload_force_n,
        w.quad_moment_nm,
        w.payload_moment_nm,
        tuple(w.gust_duration_s),
        tuple(w.gust_gap_s),
        enabled=w.enabled,
    )
    gusts = [(f.vehicle, f.t_s, f.duration_s, f.force_n) for f in mission.faults if f.kind == "gust"]
    return with_gusts(field, gusts) if gusts else field


def with_gusts(field: GustField, gusts) -> GustField:
    """``field`` with scheduled gusts: (body 0 = the payload or i = vehicle i, start s, duration
    s, peak force (3,) N), each a 1 - cos pulse on the body's three force channels that takes
    the place of the random gusts it overlaps (a channel carries one gust at a time)."""
    trains = [[(s, d, a) for s, d, a in zip(field.start[c, :n], field.duration[c, :n], field.amplitude[c, :n],
                                           strict=True)]
              for c, n in enumerate(field.count)]
    for body, t0, dur, force in gusts:
        for axis in range(3):
            c = 6 * body + axis
            keep = [g for g in trains[c] if g[0] + g[1] <= t0 or g[0] >= t0 + dur]
            trains[c] = sorted(keep + [(t0, dur, float(force[axis]))])
    k = max(1, max(len(tr) for tr in trains))
    start = np.full((len(trains), k), np.inf)
    duration = np.ones((len(trains), k))
    amplitude = np.zeros((len(trains), k))
    for c, train in enumerate(trains):
        for j, (s, d, a) in enumerate(train):
            start[c, j], duration[c, j], amplitude[c, j] = s, d, a
    return GustField(start, duration, amplitude, np.array([len(tr) for tr in trains], dtype=np.int64),
                     field.bounds)
