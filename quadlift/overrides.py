"""Mission keys set from outside the file: ``--set KEY=VALUE`` and the campaigns' grids.

A key is the dotted path the mission's own error messages use (``wind.payload_force_n``,
``controller.payload.lam``, ``events[0].payload_mass_kg``, ``formation.desired_roll_deg[2]``),
set in the file's TOML before validation, so an override means exactly what writing it in the
file would: the same defaults, the same checks, the same one-line errors (naming the key).
Two more keys mean what the command-line flags mean: ``seed`` sets the mission, wind and
link seeds together (``--seed``), ``mass_error`` is ``nominal.mass_error`` and ``controller``
is ``controller.kind``.
"""

import copy
import json
import re
import tomllib
from collections.abc import Iterable, Mapping
from typing import Any

from quadlift.mission import Mission, MissionError, parse_mission, read_mission_data

ALIASES = {"mass_error": "nominal.mass_error", "controller": "controller.kind"}
_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def parse_assignment(text: str, source: str = "--set") -> tuple[str, Any]:
    """``KEY=VALUE`` -> (key, value); VALUE is a TOML value (``1.5``, ``[1, 2, 3]``, ``true``,
    ``"circle"``), or a bare word taken as a string (``reference.kind=circle``)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise MissionError(f"{source}: got {text!r}; must be KEY=VALUE, e.g. wind.payload_force_n=12",
                           source=source)
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", raw.strip()):
            raise _error(source, key, f"got {raw.strip()!r}; must be a TOML value "
                         f"(a number, true/false, [a, b], \"text\")") from None
        value = raw.strip()
    _tokens(ALIASES.get(key, key), source)
    return key, value


def apply_overrides(data: dict, sets: Mapping[str, Any], source: str) -> dict:
    """A copy of the mission's TOML ``data`` with every key in ``sets`` set (``seed`` excluded:
    see :func:`mission_with`). Tables are created as needed; a list element must exist (in the
    file, or in the defaults when the file does not give that list)."""
    out = copy.deepcopy(data)
    resolved = None
    for key, value in sets.items():
        if key == "seed":
            continue
        tokens = _tokens(ALIASES.get(key, key), source)
        node = out
        for i, tok in enumerate(tokens[:-1]):
            nxt = tokens[i + 1]
            if isinstance(tok, str):
                if tok not in node and isinstance(nxt, int):  # a list the file leaves to the defaults
                    if resolved is None:
                        resolved = parse_mission(data, source).to_dict()
                    node[tok] = copy.deepcopy(_get(resolved, tokens[:i + 1]))
                node = node.setdefault(tok, {})
            else:
                if not tok < len(node):
                    raise _error(source, key, f"no element [{tok}] (the mission has {len(node)})")
                node = node[tok]
            if not isinstance(node, dict | list) or (isinstance(nxt, int) != isinstance(node, list)):
                where = _name(tokens[:i + 1])
                what = "a list" if isinstance(nxt, int) else "a table"
                raise _error(source, key, f"{where} is not {what} with that element")
        last = tokens[-1]
        if isinstance(last, int) and not last < len(node):
            raise _error(source, key, f"no element [{last}] (the mission has {len(node)})")
        node[last] = value
    return out


def mission_with(path, sets: Mapping[str, Any] | Iterable[tuple[str, Any]] = ()) -> Mission:
    """The mission file (``None``: the built-in paper scenario) with ``sets`` applied, validated."""
    return mission_from(*read_mission_data(path), sets)


def mission_from(data: dict, source: str,
                 sets: Mapping[str, Any] | Iterable[tuple[str, Any]] = ()) -> Mission:
    """A mission's TOML ``data`` (named ``source`` in errors) with ``sets`` applied, validated."""
    sets = dict(sets)
    src = f"{source} (with {', '.join(sorted(sets))} set)" if sets else source
    m = parse_mission(apply_overrides(data, sets, src), src)
    if "seed" in sets:
        seed = sets["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise _error(src, "seed", f"got {seed!r}; must be an integer >= 0")
        m = m.with_seed(seed)
    return m


def toml_literal(v: Any) -> str:
    """A value as TOML (for ``--set KEY=VALUE`` on a re-fly command line)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_literal(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_literal(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"not a TOML value: {v!r}")


def _tokens(key: str, source: str) -> list:
    """``events[0].t_s`` -> ["events", 0, "t_s"]."""
    out = []
    for piece in key.split("."):
        m = _PART.match(piece)
        if not m:
            raise _error(source, key, "not a mission key (dotted names, [i] for list elements, "
                         "e.g. events[0].t_s)")
        out.append(m.group(1))
        out += [int(x) for x in re.findall(r"\d+", m.group(2))]
    return out


def _error(source: str, key: str, problem: str) -> MissionError:
    """A MissionError about ``key`` whose ``problem`` is the text after it (a campaign's message
    names the flight and the key, then this problem, once)."""
    return MissionError(f"{source}: {key}: {problem}", source=source, key=key, problem=problem)


def _name(tokens: list) -> str:
    return "".join(f"[{t}]" if isinstance(t, int) else (f".{t}" if i else t) for i, t in enumerate(tokens))


def _get(d, tokens: list):
    for t in tokens:
        d = d[t]
    return d



