"""A typed parameter table served over the MAVLink parameter protocol.

Each parameter has a name (<= 16 chars), a type (``REAL32`` or ``INT32``), a default,
a valid range, a description and an optional ``on_set`` hook. Values on the wire go in
PARAM_VALUE.param_value, a float: REAL32 as is, INT32 *bytewise* (the int's four bytes
reinterpreted as a float, PX4 style; AUTOPILOT_VERSION declares PARAM_ENCODE_BYTEWISE).

``set`` validates: a value of the wrong kind, out of range, NaN, or for a read-only
parameter is refused and the current value kept (the caller echoes PARAM_VALUE either
way, which is how PX4 answers a refused PARAM_SET).
"""

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32

_F = struct.Struct("<f")
_I = struct.Struct("<i")


def int_to_wire(v: int) -> float:
    return _F.unpack(_I.pack(int(v)))[0]


def wire_to_int(f: float) -> int:
    return _I.unpack(_F.pack(f))[0]


@dataclass
class Param:
    name: str
    ptype: int
    default: float
    lo: float = -math.inf
    hi: float = math.inf
    doc: str = ""
    readonly: bool = False
    on_set: Callable[[float], None] | None = None
    value: float = math.nan

    def __post_init__(self):
        if len(self.name) > 16:
            raise ValueError(f"parameter name {self.name!r} is longer than 16 characters")
        if math.isnan(self.value):
            self.value = self.default


class ParamTable:
    """Ordered parameters: index order is insertion order."""

    def __init__(self):
        self._list: list[Param] = []
        self._by_name: dict[str, Param] = {}
        self.version = 0  # bumped on every change, so readers can cache derived values

    def add(self, name, ptype, default, lo=-math.inf, hi=math.inf, doc="", readonly=False,
            on_set=None) -> Param:
        p = Param(name, ptype, default, lo, hi, doc, readonly, on_set)
        if name in self._by_name:
            raise ValueError(f"duplicate parameter {name}")
        self._list.append(p)
        self._by_name[name] = p
        return p

    def __len__(self) -> int:
        return len(self._list)

    def __iter__(self):
        return iter(self._list)

    def __getitem__(self, name: str) -> float:
        return self._by_name[name].value

    def get(self, name: str) -> Param | None:
        return self._by_name.get(name)

    def at(self, index: int) -> Param | None:
        return self._list[index] if 0 <= index < len(self._list) else None

    def index(self, name: str) -> int:
        return self._list.index(self._by_name[name])

    def wire_value(self, p: Param) -> float:
        return int_to_wire(int(p.value)) if p.ptype == INT32 else float(p.value)

    def set(self, name: str, wire_value: float, ptype: int | None = None) -> bool:
        """Set from a PARAM_SET (wire float); True if the value changed or was accepted."""
        p = self._by_name.get(name)
        if p is None or p.readonly:
            return False
        try:
            if p.ptype == INT32:
                # accept bytewise ints (the declared encoding) and, from tools that
                # send plain floats with type REAL32, integral float values
                v = float(wire_to_int(wire_value)) if ptype in (None, INT32) else float(wire_value)
                if ptype == REAL32 and v != int(v):
                    return False
            else:
                v = float(wire_value)
        except (OverflowError, ValueError, struct.error):
            return False
        if not math.isfinite(v) or not (p.lo <= v <= p.hi):
            return False
        p.value = v
        self.version += 1
        if p.on_set is not None:
            p.on_set(v)
        return True

    def set_value(self, name: str, v: float) -> None:
        """Set a native value (not a wire float) without validation hooks, e.g. at start-up."""
        self._by_name[name].value = float(v)
        self.version += 1

    def as_dict(self) -> dict[str, float]:
        return {p.name: p.value for p in self._list}
