"""Campaign files: a base mission and what varies, expanded into flights (docs/CAMPAIGNS.md).

Pure: reading, validating and expanding; ``quadlift.sweep`` flies the flights. Every flight
is validated as a mission before anything flies, so a typo in a key or a value out of range
is one line naming the flight and the key, and exit 2, never a campaign that fails late.
"""

import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadlift.mission import MissionError
from quadlift.overrides import mission_from

MODES = ("run", "fly", "fly-realtime")
_TOP = ("name", "description", "mission", "generate", "mode", "set", "grid", "random", "report")
BASE = "base"  # a grid value that sets nothing: the flight keeps its base mission's own value


class CampaignError(Exception):
    """Bad campaign input; ``str(e)`` is the whole one-line message."""


@dataclass(frozen=True)
class Flight:
    """One flight of a campaign: its index, the values varied for it, and its identity."""

    index: int
    values: dict  # varied key -> value (grid keys, then random keys, in the file's order)
    draw: int | None = None  # which seeded random draw of its grid cell, if any

    @property
    def key(self) -> str:
        """Stable identity for --resume: the varied values (and draw), canonical JSON."""
        return json.dumps({"values": self.values, "draw": self.draw}, sort_keys=True)


@dataclass(frozen=True)
class Campaign:
    """A validated campaign: ``flights`` in order; ``sets`` are applied to all of them."""

    name: str
    description: str
    source: str
    # the base mission: as given ("" = the built-in paper scenario) -> (resolved path or None, its
    # TOML text or None); one entry, or one per value of a ``mission`` grid axis. The text is
    # shipped to the workers: they need not share files with the client.
    missions: dict
    mode: str
    sets: dict
    grid_keys: tuple
    random_keys: tuple
    cell_keys: tuple  # what the report groups by
    flights: tuple = field(repr=False)
    pivot: tuple = ()  # (row key, column key): the report's grid tables
    # [generate]: (seed, count) of the drawn missions (quadlift.generate), and the draws the
    # mission checks refused: (the draw's name, its one-line reason), counted, never flown
    generate: tuple | None = None
    refused: tuple = ()

    def overrides(self, flight: Flight) -> dict:
        """The mission keys set for ``flight`` (the ``mission`` axis picks the base instead; a
        ``"base"`` grid value sets nothing)."""
        return {k: v for k, v in {**self.sets, **flight.values}.items() if k != "mission" and v != BASE}

    def base(self, flight: Flight) -> tuple[str | None, str | None]:
        """(path, text) of the flight's base mission."""
        return self.missions[flight.values.get("mission", self._default)]

    def drawn(self, flight: Flight) -> tuple[int, int] | None:
        """(seed, draw) of the flight's mission when it is a drawn one."""
        name = flight.values.get("mission", self._default)
        if self.generate is None or not name.startswith("drawn "):
            return None
        seed, k = name[len("drawn "):].split(":")
        return int(seed), int(k)

    @property
    def _default(self) -> str:
        return next(iter(self.missions))


def load_campaign(path: str | Path) -> Campaign:
    """Read, validate and expand a campaign file."""
    src = str(path)
    data = tomllib.loads(_read(Path(path), src, "campaign"))
    for k in data:
        if k not in _TOP:
            raise CampaignError(f"{src}: {k}: unknown key; allowed keys: {', '.join(sorted(_TOP))}")
    name = _str(data.get("name", Path(path).stem), "name", src)
    mode = _str(data.get("mode", "run"), "mode", src)
    if mode not in MODES:
        raise CampaignError(f"{src}: mode: got {mode!r}; must be one of {', '.join(MODES)}")
    sets = _table(data.get("set", {}), "set", src)
    grid = _table(data.get("grid", {}), "grid", src)
    axes = {k: _axis(v, f"grid.{k}", src) for k, v in grid.items()}
    if "mission" in axes and "mission" in data:
        raise CampaignError(f"{src}: mission: given both at the top and as a grid axis")
    if "mission" in sets:
        raise CampaignError(f"{src}: set.mission: the base mission is the top-level `mission` key")
    generate, refused = None, ()
    if "generate" in data:
        if "mission" in axes or "mission" in data:
            raise CampaignError(f"{src}: generate: the missions are drawn; give no `mission` as well")
        generate = _generate(data["generate"], src)
        missions, refused = _drawn(*generate)
        axes = {"mission": list(missions), **axes}
    else:
        given = axes.get("mission", [data.get("mission", "")])
        missions = {rel: _mission_file(path, _str(rel, "mission", src), src) for rel in given}
    rnd = _table(data.get("random", {}), "random", src)
    draws = rnd.pop("draws", 0)
    rseed = rnd.pop("seed", 1)
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 0:
        raise CampaignError(f"{src}: random.draws: got {draws!r}; must be an integer >= 0")
    if isinstance(rseed, bool) or not isinstance(rseed, int) or rseed < 0:
        raise CampaignError(f"{src}: random.seed: got {rseed!r}; must be an integer >= 0")
    laws = {k: _law(v, f"random.{k}", src) for k, v in rnd.items()}
    if laws and not draws:
        raise CampaignError(f"{src}: random: {', '.join(laws)} given but random.draws = 0")
    grid_keys = [k for a in axes for k in a.split(",")]
    for k in laws:
        if k in grid_keys:
            raise CampaignError(f"{src}: random.{k}: also in [grid]; vary a key one way")
    flights = []
    cells = list(itertools.product(*axes.values())) if axes else [()]
    for c, combo in enumerate(cells):
        values = {}
        for k, v in zip(axes, combo, strict=True):
            values.update(zip(k.split(","), v, strict=True) if "," in k else [(k, v)])
        if not draws:
            flights.append(Flight(len(flights), values))
            continue
        for d in range(draws):
            rng = np.random.default_rng([rseed, c, d])
            drawn = {k: law(rng) for k, law in laws.items()}
            flights.append(Flight(len(flights), {**values, **drawn}, d))
    rep = _table(data.get("report", {}), "report", src)
    default_cells = tuple(k for k in grid_keys if k != "seed" and not (generate and k == "mission"))
    cell_keys = tuple(_keys(rep.pop("cells", list(default_cells)), "report.cells", src))
    pivot = tuple(_keys(rep.pop("pivot", []), "report.pivot", src))
    for k in rep:
        raise CampaignError(f"{src}: report.{k}: unknown key; allowed keys: cells, pivot")
    if pivot and (len(pivot) != 2 or not set(pivot) <= set(cell_keys)):
        raise CampaignError(f"{src}: report.pivot: got {list(pivot)}; must be two of the report's "
                            f"cells ({', '.join(cell_keys)}): the rows' key and the columns' key")
    for k in cell_keys:
        if k not in grid_keys and k not in laws:
            raise CampaignError(f"{src}: report.cells: {k!r} is not a varied key "
                                f"({', '.join([*grid_keys, *laws]) or 'none'})")
    camp = Campaign(name, _str(data.get("description", ""), "description", src), src, missions,
                    mode, sets, tuple(grid_keys), tuple(laws), cell_keys, tuple(flights), pivot, generate,
                    refused)
    _validate(camp)
    return camp


def _generate(v, src) -> tuple[int, int]:
    """[generate]: seed = S (default 1), missions = M: the drawn missions S:0 .. S:M-1."""
    t = _table(v, "generate", src)
    for k in t:
        if k not in ("seed", "missions"):
            raise CampaignError(f"{src}: generate.{k}: unknown key; allowed keys: missions, seed")
    seed, count = t.get("seed", 1), t.get("missions")
    for key, x, lo in (("seed", seed, 0), ("missions", count, 1)):
        if isinstance(x, bool) or not isinstance(x, int) or x < lo:
            raise CampaignError(f"{src}: generate.{key}: got {x!r}; must be an integer >= {lo}")
    return seed, count


def _drawn(seed: int, count: int) -> tuple[dict, tuple]:
    """The drawn missions the checks accept ({name: (None, text)}), and those they refuse."""
    from quadlift.generate import drawn_name, drawn_text

    missions, refused = {}, []
    for k in range(count):
        try:
            missions[drawn_name(seed, k)] = (None, drawn_text(seed, k))
        except MissionError as e:
            refused.append((drawn_name(seed, k), str(e)))
    return missions, tuple(refused)


def _read(p: Path, what: str, kind: str) -> str:
    """The text of a TOML file (syntax checked), or a CampaignError that starts with ``what``:
    the same wording as a mission file's errors."""
    try:
        text = p.read_bytes().decode("utf-8")
        tomllib.loads(text)
    except FileNotFoundError:
        raise CampaignError(f"{what}: file not found") from None
    except IsADirectoryError:
        raise CampaignError(f"{what}: is a directory; must be a {kind} file (.toml)") from None
    except OSError as e:
        raise CampaignError(f"{what}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise CampaignError(f"{what}: invalid TOML: not UTF-8 ({e.reason} at byte {e.start})") from None
    except tomllib.TOMLDecodeError as e:
        raise CampaignError(f"{what}: invalid TOML: {e}") from None
    return text


def _mission_file(campaign_path, rel: str, src: str) -> tuple[str | None, str | None]:
    if not rel:
        return None, None
    p = (Path(campaign_path).parent / rel).resolve()
    if not p.exists():
        raise CampaignError(f"{src}: mission: {rel}: no such mission file (relative to the campaign "
                            f"file: {p})")
    return str(p), _read(p, f"{src}: mission: {rel}", "mission")


def _validate(camp: Campaign) -> None:
    """Every flight is a valid mission."""
    for f in camp.flights:
        path, text = camp.base(f)
        try:
            mission_from(tomllib.loads(text) if text else {}, path or f.values.get("mission") or "<defaults>",
                         camp.overrides(f))
        except MissionError as e:
            what = describe(f.values)
            where = f"{e.key}: {e.problem}" if e.key else e.problem
            raise CampaignError(f"{camp.source}: flight {f.index}"
                                + (f" ({what})" if what else "") + f": {where}") from None


def describe(values: dict) -> str:
    """``key=value, ...`` of a flight's varied values."""
    return ", ".join(f"{k}={_show(v)}" for k, v in values.items())


def _show(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else json.dumps(v) if not isinstance(v, str) else v


def _str(v, key, src) -> str:
    if not isinstance(v, str):
        raise CampaignError(f"{src}: {key}: got {v!r}; must be a string")
    return v


def _keys(v, key, src) -> list:
    if not (isinstance(v, list) and all(isinstance(k, str) for k in v)):
        raise CampaignError(f"{src}: {key}: got {v!r}; must be a list of mission keys, e.g. [\"seed\"]")
    return v


def _table(v, key, src) -> dict:
    if not isinstance(v, dict):
        raise CampaignError(f"{src}: {key}: must be a table")
    return dict(v)


def _axis(v, key, src) -> list:
    """A grid axis: a non-empty list, or {from = a, to = b[, step = s]} of integers. Keys joined
    by commas ("link.delay_ms,link.jitter_ms") vary together: each value is a list of one value
    per key."""
    if isinstance(v, list):
        if not v:
            raise CampaignError(f"{src}: {key}: empty list; give at least one value")
        width = len(key.split(","))
        if width > 1 and not all(isinstance(x, list) and len(x) == width for x in v):
            raise CampaignError(f"{src}: {key}: {width} keys vary together: every value must be a "
                                f"list of {width}, e.g. [{', '.join(['1'] * width)}]")
        return v
    if isinstance(v, dict) and set(v) <= {"from", "to", "step"} and {"from", "to"} <= set(v):
        a, b, s = v["from"], v["to"], v.get("step", 1)
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in (a, b, s)) or s <= 0 or b < a:
            raise CampaignError(f"{src}: {key}: from/to/step must be integers with from <= to, step > 0")
        return list(range(a, b + 1, s))
    raise CampaignError(f"{src}: {key}: got {v!r}; must be a list of values or "
                        f"{{from = 1, to = 10}}")


def _law(v, key, src):
    """A random draw: {uniform = [lo, hi]}, {choice = [...]} or {integers = [lo, hi]}."""
    if isinstance(v, dict) and len(v) == 1:
        (kind, arg), = v.items()
        if kind in ("uniform", "integers") and isinstance(arg, list) and len(arg) == 2 and all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in arg):
            lo, hi = arg
            if hi < lo:
                raise CampaignError(f"{src}: {key}: {kind} bounds must be [low, high] with low <= high")
            if kind == "uniform":
                return lambda rng: float(rng.uniform(lo, hi))
            return lambda rng: int(rng.integers(int(lo), int(hi), endpoint=True))
        if kind == "choice" and isinstance(arg, list) and arg:
            return lambda rng: arg[int(rng.integers(len(arg)))]
    raise CampaignError(f"{src}: {key}: got {v!r}; must be {{uniform = [lo, hi]}}, "
                        f"{{integers = [lo, hi]}} or {{choice = [a, b, ...]}}")
