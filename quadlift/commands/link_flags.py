"""``--link-*`` flags of ``quadlift sitl`` and ``quadlift fly``: the mission's [link], every channel.

A flag sets its key on every channel (both directions of each vehicle's API and GCS links
and the payload stream), over what the mission file says; ``--link-outage`` adds an
outage on every link. Per-channel values need the mission file (docs/MISSION_FORMAT.md).
"""

import math

from quadlift.mission import CHANNELS, MissionError, parse_mission

FLAGS = (("loss", "--link-loss", "P", "probability a datagram is lost, 0 <= P < 1"),
         ("delay_ms", "--link-delay", "MS", "one-way delay, ms"),
         ("jitter_ms", "--link-jitter", "MS", "uniform +- jitter about the delay, ms (<= the delay)"),
         ("duplicate", "--link-duplicate", "P", "probability a datagram is delivered twice"),
         ("reorder", "--link-reorder", "P", "probability a datagram leaves FIFO order"))


def add_link_flags(p) -> None:
    g = p.add_argument_group("link impairments", "applied by the simulator in sim time, on every "
                             "channel, over the mission's [link] (docs/SITL.md)")
    for key, flag, meta, text in FLAGS:
        g.add_argument(flag, dest=f"link_{key}", type=float, default=None, metavar=meta, help=text)
    g.add_argument("--link-seed", type=int, default=None, metavar="N",
                   help="seed of the impairments (default: the mission's link.seed)")
    g.add_argument("--link-outage", action="append", default=[], metavar="START:DURATION[:V1,V2]",
                   help="every datagram on every link of the vehicles (default all) is lost from START "
                        "for DURATION sim seconds; repeatable")


def _outage(text: str, CliError) -> dict:
    parts = text.split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        start, dur = float(parts[0]), float(parts[1])
        vehicles = [int(v) for v in parts[2].split(",")] if len(parts) == 3 and parts[2] else []
        if not (math.isfinite(start) and math.isfinite(dur)):
            raise ValueError
    except ValueError:
        raise CliError(f"--link-outage: got {text!r}; must be START:DURATION or START:DURATION:V1,V2 "
                       "(sim seconds; vehicle system ids)") from None
    return {"start_s": start, "duration_s": dur, "vehicles": vehicles, "links": ["api", "gcs", "payload"]}


def apply_link_flags(m, args, CliError):
    """The mission with the ``--link-*`` flags applied, validated like a mission file."""
    values = {key: getattr(args, f"link_{key}") for key, *_ in FLAGS}
    given = {k: v for k, v in values.items() if v is not None}
    if not given and args.link_seed is None and not args.link_outage:
        return m
    d = m.to_dict()
    link = d["link"]
    for key, value in given.items():
        for ch in CHANNELS:
            link[ch][key] = value
    if args.link_seed is not None:
        link["seed"] = args.link_seed
    link["outages"] = list(link.get("outages", [])) + [_outage(o, CliError) for o in args.link_outage]
    try:
        return parse_mission(d, f"{m.source} with --link-* flags")
    except MissionError as e:
        flag = {f"link.{ch}.{key}": f for key, f, *_ in FLAGS for ch in CHANNELS}
        text = str(e)
        for k, f in flag.items():
            text = text.replace(k, f)
        raise CliError(text) from None
