"""The relay's impairment model against its specification (no sockets: exact and fast)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from netem_helpers import (
    HEARTBEAT,
    SETPOINT,
    binomial_bound,
    encoder,
    heartbeat_frame,
    parse_valid,
    setpoint_frame,
)

from sim_autopilot.netem import (
    DOWN,
    UP,
    Blackout,
    DirectionRules,
    FrameSplitter,
    GilbertElliott,
    Impairments,
    LinkModel,
    NetemConfig,
    msg_id,
)

MAV = encoder()
SP = [setpoint_frame(MAV, i) for i in range(256)]


def feed(model: LinkModel, n: int, direction: str = UP, dt: float = 0.001, t0: float = 0.0):
    """n setpoint frames at dt spacing; returns per-frame lists of emissions."""
    out = []
    for i in range(n):
        t = t0 + i * dt
        out.append(model.datagram(direction, SP[i % 256], t, t))
    return out


def one_dir(imp: Impairments, seed: int = 1, **kw) -> LinkModel:
    return LinkModel(NetemConfig(up=DirectionRules(imp), seed=seed, **kw), record=True)


@pytest.mark.parametrize(("p", "seed"), [(0.05, 1), (0.1, 2), (0.3, 3)])
def test_bernoulli_loss_rate_within_binomial_interval(p: float, seed: int) -> None:
    n = 20_000
    m = one_dir(Impairments(loss=p), seed)
    lost = sum(1 for em in feed(m, n) if not em)
    assert abs(lost - n * p) <= binomial_bound(n, p)
    assert m.counters[UP]["lost_bernoulli"] == lost
    # Bernoulli: no memory; P(lost | previous lost) ~ p as well
    flags = [d.action != "pass" for d in m.trace]
    pairs = sum(1 for a, b in itertools.pairwise(flags) if a and b)
    assert abs(pairs / max(1, lost) - p) < 0.05


def _runs(flags: list[bool]) -> list[int]:
    runs, k = [], 0
    for f in flags:
        if f:
            k += 1
        elif k:
            runs.append(k)
            k = 0
    return runs


@pytest.mark.parametrize(("p", "r", "seed"), [(0.02, 0.25, 4), (0.05, 0.5, 5)])
def test_gilbert_elliott_rate_and_burst_lengths(p: float, r: float, seed: int) -> None:
    ge = GilbertElliott(p, r)
    n = 40_000
    m = one_dir(Impairments(burst=ge), seed)
    flags = [not em for em in feed(m, n)]
    lost = sum(flags)
    runs = _runs(flags)
    # loss rate: p / (p + r); the chain is correlated, so allow a wider (x3) interval
    assert abs(lost / n - ge.loss_rate) < 3 * binomial_bound(n, ge.loss_rate) / n
    # burst length ~ Geometric(r): mean 1/r, P(len = 1) = r
    mean = sum(runs) / len(runs)
    sd = math.sqrt(1 - r) / r / math.sqrt(len(runs))
    assert abs(mean - 1 / r) < 4.5 * sd
    share_1 = sum(1 for x in runs if x == 1) / len(runs)
    assert abs(share_1 - r) < 4.5 * math.sqrt(r * (1 - r) / len(runs))
    assert m.counters[UP]["lost_burst"] == lost
    # bursty: far more back-to-back losses than a Bernoulli link of the same rate
    assert mean > 1.5 / (1 - ge.loss_rate)


def test_gilbert_elliott_partial_loss_states() -> None:
    ge = GilbertElliott(0.1, 0.1, loss_good=0.01, loss_bad=0.5)
    n = 40_000
    m = one_dir(Impairments(burst=ge), 6)
    lost = sum(1 for em in feed(m, n) if not em)
    assert ge.loss_rate == pytest.approx(0.255)
    assert abs(lost / n - ge.loss_rate) < 0.03


@pytest.mark.parametrize("in_order", [True, False])
def test_delay_plus_jitter_bounds_and_distribution(in_order: bool) -> None:
    d, j = 30.0, 50.0
    m = one_dir(Impairments(delay_ms=d, jitter_ms=j, in_order=in_order), 7)
    dt = 0.001
    ems = feed(m, 10_000, dt=dt)
    lat = [(em[0].due - i * dt) * 1000 for i, em in enumerate(ems)]
    assert min(lat) >= d - 1e-6
    assert max(lat) <= d + j + 1e-6
    dues = [em[0].due for em in ems]
    inversions = sum(1 for a, b in itertools.pairwise(dues) if b < a)
    if in_order:
        assert inversions == 0  # FIFO: jitter never reorders
    else:
        assert inversions > 1000  # 1 ms spacing, 50 ms jitter: most neighbours swap
        # the sampled delay is uniform on [d, d + j]: mean and quartiles
        lat.sort()
        n = len(lat)
        assert abs(sum(lat) / n - (d + j / 2)) < 1.0
        for q in (0.25, 0.5, 0.75):
            assert abs(lat[int(q * n)] - (d + q * j)) < 2.0
    assert m.counters[UP]["delayed"] == 10_000


def test_duplication_count_and_copies() -> None:
    p, n = 0.2, 10_000
    m = one_dir(Impairments(duplicate=p), 8)
    ems = feed(m, n)
    dups = sum(1 for em in ems if len(em) == 2)
    assert abs(dups - n * p) <= binomial_bound(n, p)
    assert m.counters[UP]["duplicated"] == dups
    assert all(em[0] == em[1] for em in ems if len(em) == 2)


def test_reordering_swaps_with_next_and_counts() -> None:
    p, n = 0.1, 10_000
    m = one_dir(Impairments(reorder=p), 9)
    order: list[int] = []
    for i in range(n):
        for e in m.datagram(UP, SP[i % 256], i * 0.001, 0.0):
            order.append(parse_valid(e.data)[0].time_boot_ms)
    order += [parse_valid(e.data)[0].time_boot_ms for e in m.expire(math.inf)]
    assert len(order) == n  # nothing lost, nothing invented
    swaps = sum(1 for a, b in itertools.pairwise(order) if (b - a) % 256 == 255)
    reordered = m.counters[UP]["reordered"]
    assert swaps == reordered
    # a segment is held with probability p unless one is already held (then it carries it)
    assert abs(reordered - n * p / (1 + p)) <= binomial_bound(n, p)


def test_reorder_hold_times_out_when_nothing_follows() -> None:
    m = one_dir(Impairments(reorder=1.0, reorder_hold_ms=20.0), 10)
    assert m.datagram(UP, SP[0], 0.0, 0.0) == []  # held
    assert m.expire(0.019) == []
    out = m.expire(0.0201)
    assert [e.data for e in out] == [SP[0]]
    assert out[0].due == pytest.approx(0.0201)
    assert m.counters[UP]["reorder_timeouts"] == 1
    assert m.counters[UP]["reordered"] == 0


@pytest.mark.parametrize("bits", [1, 3])
def test_corruption_is_caught_by_the_receivers_crc(bits: int) -> None:
    p, n = 0.3, 5_000
    m = one_dir(Impairments(corrupt=p, corrupt_bits=bits), 11)
    valid = corrupted = 0
    for i in range(n):
        (e,) = m.datagram(UP, SP[i % 256], 0.0, 0.0)
        diff = sum(bin(a ^ b).count("1") for a, b in zip(e.data, SP[i % 256], strict=True))
        if diff:
            assert diff == bits
            corrupted += 1
            assert parse_valid(e.data) == []  # the CRC (or the framing) rejects it
        else:
            valid += len(parse_valid(e.data))
    assert corrupted == m.counters[UP]["corrupted"]
    assert valid == n - corrupted
    assert abs(corrupted - n * p) <= binomial_bound(n, p)


def test_blackout_window_drops_everything_inside_only() -> None:
    m = LinkModel(NetemConfig(blackouts=(Blackout(1.0, 0.5),), seed=12))
    for direction in (UP, DOWN):
        for i in range(300):
            t = i * 0.01
            em = m.datagram(direction, SP[i % 256], t, t)
            assert (em == []) == (1.0 <= t < 1.5)
        assert m.counters[direction]["blackout"] == 50


def test_blackout_one_direction() -> None:
    m = LinkModel(NetemConfig(blackouts=(Blackout(0.0, 10.0, (DOWN,)),)))
    assert m.datagram(UP, SP[0], 1.0, 1.0)
    assert not m.datagram(DOWN, SP[0], 1.0, 1.0)


def test_per_message_rule_drops_only_setpoints() -> None:
    rules = DirectionRules(Impairments(), {SETPOINT: Impairments(loss=1.0)})
    m = LinkModel(NetemConfig(up=rules, seed=13))
    hb = heartbeat_frame(MAV, 1)
    for i in range(500):
        assert m.datagram(UP, SP[i % 256], 0.0, 0.0) == []
        assert [e.data for e in m.datagram(UP, hb, 0.0, 0.0)] == [hb]
        assert [e.data for e in m.datagram(DOWN, SP[i % 256], 0.0, 0.0)] == [SP[i % 256]]
    by = m.by_msg[UP]
    assert by["SET_POSITION_TARGET_LOCAL_NED"] == {"in": 500, "dropped": 500}
    assert by["HEARTBEAT"] == {"in": 500, "dropped": 0}
    assert msg_id("set_position_target_local_ned") == SETPOINT == msg_id(84) == msg_id("84")
    assert msg_id("HEARTBEAT") == HEARTBEAT


def test_multi_frame_datagram_is_split_and_ruled_per_frame() -> None:
    rules = DirectionRules(Impairments(), {SETPOINT: Impairments(loss=1.0)})
    m = LinkModel(NetemConfig(up=rules))
    hb = heartbeat_frame(MAV, 7)
    out = m.datagram(UP, SP[3] + hb + b"\x00garbage" + SP[4][:9], 0.0, 0.0)
    assert [e.data for e in out] == [hb, b"\x00garbage", SP[4][:9]]
    c = m.counters[UP]
    assert (c["datagrams_in"], c["frames_in"], c["unparsed_in"]) == (1, 4, 2)


def test_seeded_reproducibility_and_stream_independence() -> None:
    # no burst here: a Gilbert-Elliott chain is the channel's, shared by every type its rule
    # handles (test_burst_chain_is_shared_by_the_types_of_a_rule)
    imp = Impairments(loss=0.1, jitter_ms=20, duplicate=0.05, reorder=0.05, corrupt=0.05)
    hb = heartbeat_frame(MAV, 0)

    def run(seed: int, other_traffic: bool) -> list:
        m = LinkModel(NetemConfig.symmetric(imp, seed=seed), record=True)
        for i in range(3000):
            m.datagram(UP, SP[i % 256], i * 0.002, 0.0)
            if other_traffic and i % 3 == 0:
                m.datagram(DOWN, SP[i % 256], i * 0.002, 0.0)
                m.datagram(UP, hb, i * 0.002, 0.0)
        # a segment is held only when none is held in its direction (shared by all types)
        return [
            replace(d, action="pass" if d.action == "held" else d.action)
            for d in m.trace
            if d.direction == UP and d.msgid == SETPOINT
        ]

    a, b = run(42, False), run(42, True)
    assert len(a) == 3000
    # same seed: the same fates, whatever the other direction and other types carry
    assert a == b
    assert run(43, False) != a


def test_seeded_reproducibility_with_bursts() -> None:
    imp = Impairments(loss=0.05, burst=GilbertElliott(0.05, 0.3), jitter_ms=20, corrupt=0.05)
    hb = heartbeat_frame(MAV, 0)

    def run(seed: int) -> list:
        m = LinkModel(NetemConfig.symmetric(imp, seed=seed), record=True)
        for i in range(2000):
            m.datagram(UP, SP[i % 256] if i % 4 else hb, i * 0.002, 0.0)
        return list(m.trace)

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_burst_chain_is_shared_by_the_types_of_a_rule() -> None:
    # in Bad with r = 0 ... almost: once Bad, the next frames of any type are lost together
    m = LinkModel(NetemConfig(up=DirectionRules(Impairments(burst=GilbertElliott(1.0, 1e-9)))))
    hb = heartbeat_frame(MAV, 0)
    assert m.datagram(UP, SP[0], 0.0, 0.0)  # Good at the first frame, then Bad
    assert not m.datagram(UP, hb, 0.0, 0.0)
    assert not m.datagram(UP, SP[1], 0.0, 0.0)


def test_counters_balance() -> None:
    imp = Impairments(loss=0.1, burst=GilbertElliott(0.05, 0.3), duplicate=0.1, reorder=0.1)
    m = LinkModel(NetemConfig(up=DirectionRules(imp), blackouts=(Blackout(1, 1),), seed=14))
    emitted = sum(len(em) for em in feed(m, 5000, dt=0.001))
    emitted += len(m.expire(math.inf))
    c = m.counters[UP]
    dropped = c["lost_bernoulli"] + c["lost_burst"] + c["blackout"]
    assert c["blackout"] == 1000
    assert c["frames_in"] + c["duplicated"] == emitted + dropped


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"loss": 1.5}, "loss"),
        ({"loss": math.nan}, "loss"),
        ({"delay_ms": -1}, "delay_ms"),
        ({"jitter_ms": math.inf}, "jitter_ms"),
        ({"corrupt_bits": 0}, "corrupt_bits"),
        ({"duplicate": -0.1}, "duplicate"),
    ],
)
def test_impairment_validation_names_the_field(kw: dict, field: str) -> None:
    with pytest.raises(ValueError, match=f"^{field}:"):
        Impairments(**kw)


def test_other_validation() -> None:
    with pytest.raises(ValueError, match=r"burst\.r"):
        GilbertElliott(0.1, 0.0)
    with pytest.raises(ValueError, match=r"blackout\.duration_s"):
        Blackout(0.0, -1.0)
    with pytest.raises(ValueError, match="seed"):
        NetemConfig(seed=-1)
    with pytest.raises(ValueError, match="not a MAVLink"):
        msg_id("NO_SUCH_MESSAGE")


def test_instances_get_distinct_seeds() -> None:
    cfg = NetemConfig(seed=5)
    assert [cfg.for_instance(i).seed for i in range(2)] == [5000, 5001]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(st.sampled_from(SP[:4]), st.binary(max_size=40)), max_size=6),
       st.integers(0, 60))  # fmt: skip
def test_splitter_never_loses_or_reorders_bytes(parts: list[bytes], cut: int) -> None:
    data = b"".join(parts)
    data = data[: len(data) - min(cut, len(data))] if cut % 2 else data
    segs = FrameSplitter().split(data)
    assert b"".join(s for _, s in segs) == data
    for mid, s in segs:
        if mid == SETPOINT:
            assert s in SP
