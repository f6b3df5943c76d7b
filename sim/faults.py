"""The mission's ``[[faults]]`` on the simulator's clock: when each one starts and ends.

Pure bookkeeping shared by the SITL fleet (which applies every kind through the vehicles'
failure injection, sim/sitl/failures.py) and the in-process runner (motors and cables only:
it has no telemetry and no link). A motor's state is a scale on its command: 1 healthy, 0
off, sqrt(eff) degraded to ``eff`` of its thrust.
"""

import math

# a scheduled kind -> (FAILURE_UNIT, FAILURE_TYPE) of MAV_CMD_INJECT_FAILURE (pymavlink's values)
INJECTION = {"motor_off": (101, 1), "motor_degraded": (101, 5), "position_off": (4, 1),
             "position_stuck": (4, 2), "link_off": (105, 1)}
DEFAULT_MOTOR_EFF = 0.5  # QL_FAIL_MOT_EFF's default: a degraded motor's thrust fraction


def motor_scale(failure_type: int, efficiency: float) -> float:
    """What of its commanded speed a motor reaches: OK 1, OFF 0, SLOW sqrt(efficiency)."""
    return {0: 1.0, 1: 0.0, 5: math.sqrt(efficiency)}[failure_type]


class FaultSchedule:
    """``due(now_us)``: the (starting?, fault) edges reached since the last call, in time order."""

    def __init__(self, faults):
        edges = []
        for k, f in enumerate(faults):
            edges.append((int(round(f.t_s * 1e6)), k, True, f))
            if f.duration_s is not None:
                edges.append((int(round((f.t_s + f.duration_s) * 1e6)), k, False, f))
        self._edges = sorted(edges, key=lambda e: (e[0], e[1], e[2]))
        self._next = 0

    def due(self, now_us: int) -> list:
        out = []
        while self._next < len(self._edges) and self._edges[self._next][0] <= now_us:
            _, _, start, f = self._edges[self._next]
            out.append((start, f))
            self._next += 1
        return out
