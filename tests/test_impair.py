"""The link impairment model (quadlift.sim.sitl.impair) against its parameters: counts and timing."""

import math

import pytest
from quadlift.sim.sitl.impair import ChannelModel, LinkImpairments

from quadlift.mission import Channel, Link, Outage

TICK = 5000  # us


def run(spec, n=20000, outages=(), seed=3, per_tick=1):
    """Offer n datagrams (per_tick per tick); return the model and (sent_us, release_us, id) per delivery."""
    ch = ChannelModel(spec, outages, seed, key=7, tick_us=TICK)
    got, sent = [], {}
    t = 0
    for k in range(n):
        if k % per_tick == 0 and k:
            t += TICK
        sent[k] = t
        ch.offer(t, k)
        got += [(sent[i], t, i) for i in ch.release(t)]
    while ch.queue:
        t += TICK
        got += [(sent[i], t, i) for i in ch.release(t)]
    return ch, got


def binomial_ok(count, n, p, z=5.0):
    return abs(count - n * p) <= z * math.sqrt(n * p * (1 - p)) + 1


def test_loss_fraction_matches_its_probability():
    ch, got = run(Channel(loss=0.2))
    c = ch.counters
    assert c["offered"] == 20000 and c["lost"] + c["delivered"] == 20000
    assert binomial_ok(c["lost"], 20000, 0.2)
    assert len(got) == c["delivered"] and all(s == r for s, r, _ in got)  # no delay: same tick


def test_delay_is_rounded_to_the_tick_and_jitter_stays_in_its_band():
    ch, got = run(Channel(delay_ms=25.0, jitter_ms=5.0), n=5000, per_tick=1)
    delays = [r - s for s, r, _ in got]
    assert len(got) == 5000
    assert min(delays) >= 20000 and max(delays) <= 30000
    assert all(d % TICK == 0 for d in delays)
    assert abs(sum(delays) / len(delays) - 25000) < 1000
    assert ch.summary()["delay_sum_ms"] == pytest.approx(sum(delays) * 1e-3)


def test_fifo_unless_reordered():
    _, got = run(Channel(delay_ms=20.0, jitter_ms=20.0), n=5000, per_tick=3)
    ids = [i for _, _, i in got]
    assert ids == sorted(ids)  # FIFO: never overtaken
    ch, got = run(Channel(delay_ms=20.0, jitter_ms=20.0, reorder=0.3), n=5000, per_tick=3)
    ids = [i for _, _, i in got]
    inversions = sum(1 for a, b in zip(ids, ids[1:], strict=False) if b < a)
    assert ch.counters["reordered"] > 100 and inversions > 100


def test_duplicates_arrive_twice():
    ch, got = run(Channel(duplicate=0.1), n=10000)
    assert binomial_ok(ch.counters["duplicated"], 10000, 0.1)
    assert len(got) == 10000 + ch.counters["duplicated"]


def test_outage_drops_exactly_its_window():
    ch, got = run(Channel(), n=2000, outages=[(1_000_000, 3_000_000)])
    lost = sorted({s for s, _, _ in got} ^ set(range(0, 2000 * TICK, TICK)))
    assert lost[0] == 1_000_000 and lost[-1] == 3_000_000 - TICK
    assert ch.counters["outage"] == 400


def test_fates_depend_on_tick_and_index_not_on_what_came_before():
    a, _ = run(Channel(loss=0.5), n=100, seed=9)
    b = ChannelModel(Channel(loss=0.5), (), 9, key=7, tick_us=TICK)
    for k in range(100):
        b.offer(k * TICK, k)
    assert a.counters["lost"] == b.counters["lost"]
    c = ChannelModel(Channel(loss=0.5), (), 10, key=7, tick_us=TICK)
    for k in range(100):
        c.offer(k * TICK, k)
    assert c.counters["lost"] != b.counters["lost"]  # another seed, other fates


def test_only_impaired_channels_exist():
    link = Link(seed=1, api_down=Channel(loss=0.1), outages=(Outage(30.0, 2.0, (2,), ("api",)),))
    imp = LinkImpairments(link, 4, TICK)
    assert imp.channel(0, "api", "down") is not None and imp.channel(0, "api", "up") is None
    assert imp.channel(1, "api", "up") is not None  # vehicle 2's outage
    assert imp.channel(1, "gcs", "up") is None and imp.payload is None
    assert not LinkImpairments(Link(), 4, TICK).active
