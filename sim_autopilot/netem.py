"""A fault-injecting MAVLink relay on loopback UDP (`tandem netem`).

One `Relay` sits between a ground side (the bridge, a GCS) and one autopilot; put one in
front of each vehicle. "up" is ground -> autopilot, "down" is autopilot -> ground.

    ground ──> listen ─┐                 ┌─> upstream (the autopilot's bound port)
                       │ Relay (thread)  │
    ground <── listen ─┘                 └── upstream_bind <── autopilot

The ground side sends to `listen`; down traffic goes to the fixed `ground` address when one
is given (a ground side that listens, like MAVSDK's udpin://127.0.0.1:14540), else to the
last address that sent to `listen`. Up traffic leaves from `upstream_bind` towards
`upstream`; point an autopilot that sends first (PX4 SITL, `tandem emulate`) at
`upstream_bind`. Everything is 127.0.0.1: any other address is refused.

Each datagram is split into MAVLink frames with pymavlink (robust parsing); bytes that do
not parse (bad prefix, bad CRC, truncated tail) form segments of their own with no
message id. Each segment is handled on its own and leaves as its own datagram, by the
rules of its direction: the per-message rule for its msgid if there is one, else the
direction's default `Impairments`. In this order: blackout (dropped while a blackout window
is open, at arrival or at departure), Bernoulli loss, Gilbert-Elliott loss (the chain
belongs to the rule and moves on every segment the rule handles), corruption (bit flips),
delay (fixed + uniform jitter; FIFO per direction unless `in_order=False`), duplication
(the copy leaves with the original), reordering (the segment is held back and leaves right
after the next segment of that direction, or after `reorder_hold_ms`).

Determinism: the fate of the k-th segment of message type M in a direction (lost,
corrupted and where, duplicated, held, its delay) is drawn from an RNG keyed by (seed,
direction, M, k), so it depends on the seed, the rules and how many segments of that type
came before in that direction, never on timing, on other message types or on the other
direction (two exceptions: a Gilbert-Elliott chain is the channel's, shared by every type
its rule handles, so a burst hits consecutive frames whatever their type; and a segment is
held for reordering only when no other segment of its direction is held). A lockstep run
whose traffic is fixed therefore gets the same faults. What depends on real time: the
wall-clock departure instants (thread scheduling adds ~0.1-1 ms), whether a held
(reordered) segment leaves after the next one or by its timeout, blackout windows on the
default (wall) clock, and anything the endpoints do on wall-clock timeouts (the emulator's
lockstep timeout and its repeated LOCAL_POSITION_NED, client retries): extra or missing
traffic shifts the fates of later segments of that type. Pass `blackout_clock` (e.g. the
emulator's sim time) to make blackouts follow sim time.

Over 500 lines because the seeded link model (`LinkModel`: which frame meets which fate)
and the relay that applies it on sockets (`Relay`) are one specification read together;
the model is pure and tested alone (tests/reliability/test_netem_model.py).
"""

from __future__ import annotations

import contextlib
import heapq
import math
import random
import select
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

LOOPBACK = "127.0.0.1"
UP, DOWN = "up", "down"
DIRECTIONS = (UP, DOWN)
MAX_DELAY_MS = 60_000.0
RCVBUF_BYTES = 1 << 21

Addr = tuple[str, int]


# -- configuration ---------------------------------------------------------------------


def _prob(name: str, x: float) -> None:
    if not (isinstance(x, int | float) and math.isfinite(x) and 0.0 <= x <= 1.0):
        raise ValueError(f"{name}: must be a probability in [0, 1], got {x!r}")


@dataclass(frozen=True)
class GilbertElliott:
    """Bursty loss: a two-state Markov chain per segment. In Good a segment is lost with
    `loss_good`, in Bad with `loss_bad`; after each segment Good -> Bad with `p` and
    Bad -> Good with `r`. With the defaults, loss bursts have mean length 1/r and the
    long-run loss rate is p / (p + r)."""

    p: float
    r: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self) -> None:
        _prob("burst.p", self.p)
        _prob("burst.r", self.r)
        _prob("burst.loss_good", self.loss_good)
        _prob("burst.loss_bad", self.loss_bad)
        if self.r == 0.0:
            raise ValueError("burst.r: must be > 0 (with r = 0 the Bad state never ends)")

    @property
    def stationary_bad(self) -> float:
        """Long-run fraction of segments seen in the Bad state."""
        return self.p / (self.p + self.r) if self.p + self.r > 0 else 0.0

    @property
    def loss_rate(self) -> float:
        """Long-run loss probability of the chain alone."""
        b = self.stationary_bad
        return b * self.loss_bad + (1.0 - b) * self.loss_good


@dataclass(frozen=True)
class Impairments:
    """What happens to the segments one rule handles (probabilities per segment)."""

    loss: float = 0.0
    burst: GilbertElliott | None = None
    delay_ms: float = 0.0
    jitter_ms: float = 0.0  # extra delay uniform in [0, jitter_ms]
    in_order: bool = True  # jitter never reorders (a serial radio link); False: netem-like
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_hold_ms: float = 50.0  # a held segment leaves after this if nothing follows
    corrupt: float = 0.0
    corrupt_bits: int = 1  # bits flipped in a corrupted segment (odd: always CRC-detected)

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder", "corrupt"):
            _prob(name, getattr(self, name))
        for name in ("delay_ms", "jitter_ms", "reorder_hold_ms"):
            x = getattr(self, name)
            if not (isinstance(x, int | float) and math.isfinite(x) and 0 <= x <= MAX_DELAY_MS):
                raise ValueError(f"{name}: must be in [0, {MAX_DELAY_MS:g}] ms, got {x!r}")
        if not (isinstance(self.corrupt_bits, int) and 1 <= self.corrupt_bits <= 64):
            raise ValueError(
                f"corrupt_bits: must be an integer in [1, 64], got {self.corrupt_bits!r}"
            )
        if self.burst is not None and not isinstance(self.burst, GilbertElliott):
            raise ValueError("burst: must be a GilbertElliott or None")


IMPAIRMENT_FIELDS = tuple(f.name for f in fields(Impairments))


@dataclass(frozen=True)
class DirectionRules:
    """The default impairments of one direction and per-message-id overrides."""

    default: Impairments = field(default_factory=Impairments)
    by_msg: Mapping[int, Impairments] = field(default_factory=dict)

    def rule_for(self, msgid: int | None) -> tuple[int | None, Impairments]:
        """(rule key, impairments) for a segment: key None is the default rule."""
        if msgid is not None and msgid in self.by_msg:
            return msgid, self.by_msg[msgid]
        return None, self.default


@dataclass(frozen=True)
class Blackout:
    """Nothing passes in `directions` for `duration_s` from `start_s` (blackout clock,
    seconds since the relay started unless a `blackout_clock` is given)."""

    start_s: float
    duration_s: float
    directions: tuple[str, ...] = DIRECTIONS

    def __post_init__(self) -> None:
        for name in ("start_s", "duration_s"):
            x = getattr(self, name)
            if not (isinstance(x, int | float) and math.isfinite(x) and x >= 0):
                raise ValueError(f"blackout.{name}: must be a finite number >= 0, got {x!r}")
        bad = [d for d in self.directions if d not in DIRECTIONS]
        if bad or not self.directions:
            raise ValueError(f"blackout.directions: must be a subset of {DIRECTIONS}, got {bad}")

    def covers(self, direction: str, t: float) -> bool:
        return direction in self.directions and self.start_s <= t < self.start_s + self.duration_s


@dataclass(frozen=True)
class NetemConfig:
    """Everything a relay does: rules per direction, blackout windows, the seed."""

    up: DirectionRules = field(default_factory=DirectionRules)
    down: DirectionRules = field(default_factory=DirectionRules)
    blackouts: tuple[Blackout, ...] = ()
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: must be an integer >= 0, got {self.seed!r}")

    @classmethod
    def symmetric(cls, imp: Impairments, seed: int = 0, **kw: Any) -> NetemConfig:
        """The same default impairments in both directions."""
        return cls(up=DirectionRules(imp), down=DirectionRules(imp), seed=seed, **kw)

    def rules(self, direction: str) -> DirectionRules:
        return self.up if direction == UP else self.down

    def for_instance(self, i: int) -> NetemConfig:
        """The config of the relay in front of vehicle i: its own seed (seed * 1000 + i),
        so two vehicles never see the same fault sequence."""
        return replace(self, seed=self.seed * 1000 + i)


def msg_id(msg: int | str) -> int:
    """A MAVLink message id from an id or a name (``SET_POSITION_TARGET_LOCAL_NED``)."""
    if isinstance(msg, int) and not isinstance(msg, bool):
        if not 0 <= msg < 2**24:
            raise ValueError(f"message id {msg}: must be in [0, 2^24)")
        return msg
    name = str(msg).strip().upper()
    if name.isdigit():
        return msg_id(int(name))
    mid = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
    if not isinstance(mid, int):
        raise ValueError(f"message {msg!r}: not a MAVLink common message name or id")
    return mid


def msg_name(mid: int | None) -> str:
    if mid is None:
        return "UNPARSED"
    cls = mavlink.mavlink_map.get(mid)
    return cls.msgname if cls is not None else f"UNKNOWN_{mid}"


def loopback_addr(text: str | Addr, what: str = "address") -> Addr:
    """Parse ``127.0.0.1:PORT`` (or a tuple); anything but 127.0.0.1 is refused."""
    if isinstance(text, tuple):
        host, port = text
    else:
        host, sep, port_s = str(text).rpartition(":")
        if not sep or not port_s.isdigit():
            raise ValueError(f"{what} {text!r}: must look like 127.0.0.1:PORT")
        port = int(port_s)
    if host != LOOPBACK:
        raise ValueError(
            f"{what} {host}:{port}: only {LOOPBACK} is allowed (the relay is loopback-only; "
            "it must never put a vehicle link on a network)"
        )
    if not (isinstance(port, int) and 0 <= port <= 65535):
        raise ValueError(f"{what} {host}:{port}: port must be in [0, 65535]")
    return (host, port)


# -- framing ---------------------------------------------------------------------------


class FrameSplitter:
    """Splits a datagram into (msgid | None, bytes) segments whose concatenation is the
    datagram. Valid frames (and frames of ids unknown to the dialect) carry their msgid;
    everything else (bad prefix, bad CRC, bad flags, a truncated tail) carries None."""

    def __init__(self) -> None:
        self._p = mavlink.MAVLink(None)
        self._p.robust_parsing = True

    def split(self, data: bytes) -> list[tuple[int | None, bytes]]:
        p = self._p
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mavlink.HEADER_LEN_V1 + 2
        p.have_prefix_error = False
        try:
            msgs = p.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on garbage: keep it as bytes
            return [(None, bytes(data))]
        out: list[tuple[int | None, bytes]] = []
        used = 0
        for m in msgs:
            raw = bytes(m.get_msgbuf())
            if m.get_type() == "BAD_DATA":
                out.append((None, raw))
            elif isinstance(m, mavlink.MAVLink_unknown):
                out.append((_header_msgid(raw), raw))
            else:
                out.append((m.get_msgId(), raw))
            used += len(raw)
        if used < len(data):
            out.append((None, bytes(data[used:])))
        if b"".join(s for _, s in out) != bytes(data):  # never reorder or lose bytes
            return [(None, bytes(data))]
        return out


def _header_msgid(raw: bytes) -> int | None:
    if len(raw) >= 10 and raw[0] == mavlink.PROTOCOL_MARKER_V2:
        return raw[7] | (raw[8] << 8) | (raw[9] << 16)
    if len(raw) >= 6 and raw[0] == mavlink.PROTOCOL_MARKER_V1:
        return raw[5]
    return None


# -- the impairment model (no sockets, no clock of its own) -----------------------------

COUNTER_NAMES = (
    "datagrams_in",
    "frames_in",  # segments: MAVLink frames and unparsed byte runs
    "unparsed_in",
    "bytes_in",
    "lost_bernoulli",
    "lost_burst",
    "blackout",
    "corrupted",
    "duplicated",
    "delayed",
    "reordered",  # held back and left after a later segment
    "reorder_timeouts",  # held back and left by its hold timeout
    "sent",
    "bytes_out",
    "no_route",  # down traffic before any ground address is known
    "send_errors",
)


@dataclass(frozen=True)
class Emission:
    """A segment due to leave in `direction` at `due` (relay clock, seconds)."""

    due: float
    direction: str
    data: bytes


@dataclass(frozen=True)
class Decision:
    """What happened to one segment (kept when the model records)."""

    direction: str
    index: int  # k: this segment's rank among segments of its type in its direction
    msgid: int | None
    action: str  # "pass", "lost_bernoulli", "lost_burst", "blackout", "held"
    delay_s: float
    corrupted: bool
    duplicated: bool


class LinkModel:
    """The deterministic core of the relay: segments in, emissions out. Not thread-safe
    (the Relay holds a lock around it)."""

    def __init__(self, config: NetemConfig, record: bool = False) -> None:
        self.config = config
        self.counters: dict[str, dict[str, int]] = {
            d: dict.fromkeys(COUNTER_NAMES, 0) for d in DIRECTIONS
        }
        self.by_msg: dict[str, dict[str, dict[str, int]]] = {d: {} for d in DIRECTIONS}
        self.trace: deque[Decision] | None = deque(maxlen=1_000_000) if record else None
        self._index: dict[tuple[str, int | None], int] = {}
        self._ge_bad: dict[tuple[str, int | None], bool] = {}
        self._last_due = dict.fromkeys(DIRECTIONS, -math.inf)
        self._held: dict[str, tuple[float, list[Emission]] | None] = dict.fromkeys(DIRECTIONS)
        self._extra_blackouts: list[Blackout] = []
        self.splitter = FrameSplitter()

    # rules
    def set_config(self, config: NetemConfig) -> None:
        self.config = config

    def add_blackout(self, b: Blackout) -> None:
        self._extra_blackouts.append(b)

    def in_blackout(self, direction: str, tb: float) -> bool:
        for b in (*self.config.blackouts, *self._extra_blackouts):
            if b.covers(direction, tb):
                return True
        return False

    # traffic
    def datagram(self, direction: str, data: bytes, now: float, tb: float) -> list[Emission]:
        """One datagram arriving in `direction` at relay time `now` (blackout time tb)."""
        c = self.counters[direction]
        c["datagrams_in"] += 1
        c["bytes_in"] += len(data)
        out: list[Emission] = []
        for mid, seg in self.splitter.split(data):
            out.extend(self.segment(direction, mid, seg, now, tb))
        return out

    def segment(
        self, direction: str, mid: int | None, seg: bytes, now: float, tb: float
    ) -> list[Emission]:
        c = self.counters[direction]
        stream = (direction, mid)
        k = self._index.get(stream, 0)
        self._index[stream] = k + 1
        c["frames_in"] += 1
        if mid is None:
            c["unparsed_in"] += 1
        m = self.by_msg[direction].setdefault(msg_name(mid), {"in": 0, "dropped": 0})
        m["in"] += 1
        rng = random.Random(_key(self.config.seed, direction, mid, k))
        u_loss, u_ge_loss, u_ge_move, u_corrupt, u_jitter, u_dup, u_reorder = (
            rng.random() for _ in range(7)
        )
        key, imp = self.config.rules(direction).rule_for(mid)

        action = "pass"
        if imp.burst is not None:
            ge = imp.burst
            bad = self._ge_bad.get((direction, key), False)
            ge_lost = u_ge_loss < (ge.loss_bad if bad else ge.loss_good)
            self._ge_bad[(direction, key)] = (u_ge_move >= ge.r) if bad else (u_ge_move < ge.p)
        else:
            ge_lost = False
        if self.in_blackout(direction, tb):
            action = "blackout"
        elif u_loss < imp.loss:
            action = "lost_bernoulli"
        elif ge_lost:
            action = "lost_burst"
        if action != "pass":
            c[action] += 1
            m["dropped"] += 1
            self._record(direction, k, mid, action, 0.0, False, False)
            return []

        corrupted = u_corrupt < imp.corrupt
        if corrupted:
            seg = _flip_bits(seg, imp.corrupt_bits, rng)
            c["corrupted"] += 1
        delay = (imp.delay_ms + u_jitter * imp.jitter_ms) / 1000.0
        if delay > 0:
            c["delayed"] += 1
        due = now + delay
        if imp.in_order:
            due = max(due, self._last_due[direction])
        items = [Emission(due, direction, seg)]
        duplicated = u_dup < imp.duplicate
        if duplicated:
            items.append(Emission(due, direction, seg))
            c["duplicated"] += 1

        held = self._held[direction]
        if u_reorder < imp.reorder and held is None:
            self._held[direction] = (now + imp.reorder_hold_ms / 1000.0, items)
            self._record(direction, k, mid, "held", delay, corrupted, duplicated)
            return []
        self._last_due[direction] = max(self._last_due[direction], due)
        if held is not None:
            self._held[direction] = None
            c["reordered"] += 1
            items += [Emission(max(e.due, due), direction, e.data) for e in held[1]]
        self._record(direction, k, mid, "pass", delay, corrupted, duplicated)
        return items

    def expire(self, now: float) -> list[Emission]:
        """Held segments whose hold time is over leave now."""
        out: list[Emission] = []
        for d in DIRECTIONS:
            held = self._held[d]
            if held is not None and held[0] <= now:
                self._held[d] = None
                self.counters[d]["reorder_timeouts"] += 1
                for e in held[1]:
                    due = max(e.due, now)
                    self._last_due[d] = max(self._last_due[d], due)
                    out.append(Emission(due, d, e.data))
        return out

    def next_deadline(self) -> float:
        held = [h[0] for h in self._held.values() if h is not None]
        return min(held) if held else math.inf

    def held_count(self, direction: str) -> int:
        h = self._held[direction]
        return 0 if h is None else len(h[1])

    def _record(self, d: str, k: int, mid: int | None, action: str, delay: float, cor: bool,
                dup: bool) -> None:  # fmt: skip
        if self.trace is not None:
            self.trace.append(Decision(d, k, mid, action, delay, cor, dup))


def _key(seed: int, direction: str, mid: int | None, k: int) -> int:
    """The RNG key of the k-th segment of type mid (None: unparsed bytes) in a direction."""
    stream = (seed * 2 + DIRECTIONS.index(direction)) * (2**24 + 1) + (
        2**24 if mid is None else mid
    )
    return (stream << 40) | k


def _flip_bits(seg: bytes, n: int, rng: random.Random) -> bytes:
    buf = bytearray(seg)
    nbits = len(buf) * 8
    for pos in rng.sample(range(nbits), min(n, nbits)):
        buf[pos >> 3] ^= 1 << (pos & 7)
    return bytes(buf)


# -- the relay -------------------------------------------------------------------------


class Relay:
    """A fault-injecting UDP relay in front of one autopilot (see the module docstring).

    Thread-safe API: `start`/`stop` (or `with`), `set_config`, `update`, `clear_rule`,
    `blackout`, `counters`, `pending`. Ports are bound in the constructor (port 0: any free
    port; read `listen_addr` / `upstream_bind_addr`)."""

    def __init__(
        self,
        listen: str | Addr,
        upstream: str | Addr,
        config: NetemConfig | None = None,
        *,
        ground: str | Addr | None = None,
        upstream_bind: str | Addr = (LOOPBACK, 0),
        clock: Callable[[], float] = time.monotonic,
        blackout_clock: Callable[[], float] | None = None,
        record: bool = False,
    ) -> None:
        self.upstream = loopback_addr(upstream, "upstream")
        self.ground_fixed = None if ground is None else loopback_addr(ground, "ground")
        self.ground: Addr | None = self.ground_fixed
        self._clock = clock
        self._blackout_clock = blackout_clock
        self._t0 = clock()
        self.model = LinkModel(config or NetemConfig(), record=record)
        self._lock = threading.RLock()
        self._heap: list[tuple[float, int, Emission]] = []
        self._seq = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self.errors: list[str] = []
        self.ground_sock = self._bind(loopback_addr(listen, "listen"))
        try:
            self.upstream_sock = self._bind(loopback_addr(upstream_bind, "upstream_bind"))
        except OSError:
            self.ground_sock.close()
            raise

    @staticmethod
    def _bind(addr: Addr) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with contextlib.suppress(OSError):
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        try:
            s.bind(addr)
        except OSError:
            s.close()
            raise
        s.setblocking(False)
        return s

    # -- lifecycle ---------------------------------------------------------------------
    @property
    def listen_addr(self) -> Addr:
        return self.ground_sock.getsockname()

    @property
    def upstream_bind_addr(self) -> Addr:
        return self.upstream_sock.getsockname()

    def start(self) -> Relay:
        with self._lock:
            self._t0 = self._clock()
        self._thread = threading.Thread(target=self._run, name="netem", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the sockets; undelivered segments are discarded."""
        self._stop.set()
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        for s in (self.ground_sock, self.upstream_sock, self._wake_r, self._wake_w):
            s.close()

    def __enter__(self) -> Relay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- run-time control ----------------------------------------------------------------
    @property
    def config(self) -> NetemConfig:
        with self._lock:
            return self.model.config

    def set_config(self, config: NetemConfig) -> None:
        """Replace every rule (the seed, segment indices and chain states carry on)."""
        with self._lock:
            self.model.set_config(replace(config, seed=self.model.config.seed))
        self._wake()

    def update(self, direction: str = "both", msg: int | str | None = None, **changes: Any) -> None:
        """Change fields of a rule at run time: the direction default (msg None) or the rule
        of one message (created from the default when absent). Example:
        ``relay.update("up", "SET_POSITION_TARGET_LOCAL_NED", loss=1.0)``."""
        bad = sorted(set(changes) - set(IMPAIRMENT_FIELDS))
        if bad:
            raise ValueError(f"unknown impairment field(s) {bad}; known: {IMPAIRMENT_FIELDS}")
        dirs = _directions(direction)
        mid = None if msg is None else msg_id(msg)
        with self._lock:
            cfg = self.model.config
            for d in dirs:
                rules = cfg.rules(d)
                if mid is None:
                    rules = replace(rules, default=replace(rules.default, **changes))
                else:
                    base = rules.by_msg.get(mid, rules.default)
                    rules = replace(rules, by_msg={**rules.by_msg, mid: replace(base, **changes)})
                cfg = replace(cfg, **{d: rules})
            self.model.set_config(cfg)
        self._wake()

    def clear_rule(self, direction: str, msg: int | str) -> None:
        """Remove a per-message rule (that message follows the default again)."""
        mid = msg_id(msg)
        with self._lock:
            cfg = self.model.config
            for d in _directions(direction):
                rules = cfg.rules(d)
                by = {k: v for k, v in rules.by_msg.items() if k != mid}
                cfg = replace(cfg, **{d: replace(rules, by_msg=by)})
            self.model.set_config(cfg)

    def blackout(self, duration_s: float, start_in_s: float = 0.0, direction: str = "both") -> None:
        """Open a blackout window `start_in_s` from now on the blackout clock."""
        with self._lock:
            start = self._tb() + start_in_s
            self.model.add_blackout(Blackout(start, duration_s, _directions(direction)))

    def counters(self) -> dict[str, Any]:
        """A snapshot: {"up": {...}, "down": {...}, "by_msg": {"up": {...}, ...},
        "pending": {"up": n, "down": n}}; see COUNTER_NAMES."""
        with self._lock:
            out: dict[str, Any] = {d: dict(self.model.counters[d]) for d in DIRECTIONS}
            out["by_msg"] = {
                d: {k: dict(v) for k, v in self.model.by_msg[d].items()} for d in DIRECTIONS
            }
            out["pending"] = self._pending()
            return out

    def pending(self) -> dict[str, int]:
        """Segments inside the relay not yet sent (scheduled or held), per direction."""
        with self._lock:
            return self._pending()

    def _pending(self) -> dict[str, int]:
        n = {d: self.model.held_count(d) for d in DIRECTIONS}
        for _, _, e in self._heap:
            n[e.direction] += 1
        return n

    def elapsed(self) -> float:
        return self._clock() - self._t0

    def _tb(self) -> float:
        return self._blackout_clock() if self._blackout_clock is not None else self.elapsed()

    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")

    # -- the loop ----------------------------------------------------------------------
    def _run(self) -> None:
        socks = [self.ground_sock, self.upstream_sock, self._wake_r]
        while not self._stop.is_set():
            try:
                with self._lock:
                    now = self.elapsed()
                    nxt = min(self._heap[0][0] if self._heap else math.inf,
                              self.model.next_deadline())  # fmt: skip
                timeout = min(max(nxt - now, 0.0), 0.05)
                readable, _, _ = select.select(socks, [], [], timeout)
                with self._lock:
                    now = self.elapsed()
                    for s in readable:
                        if s is self._wake_r:
                            with contextlib.suppress(OSError):
                                self._wake_r.recv(4096)
                        else:
                            self._drain(s, now)
                    self._schedule(self.model.expire(now))
                    self._send_due(self.elapsed())
            except Exception as exc:  # never let one bad datagram stop the relay
                if len(self.errors) < 100:
                    self.errors.append(repr(exc))

    def _drain(self, s: socket.socket, now: float) -> None:
        tb = self._tb()
        for _ in range(512):
            try:
                data, addr = s.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if s is self.ground_sock:
                if self.ground_fixed is None:
                    self.ground = addr
                self._schedule(self.model.datagram(UP, data, now, tb))
            else:
                self._schedule(self.model.datagram(DOWN, data, now, tb))

    def _schedule(self, items: Iterable[Emission]) -> None:
        for e in items:
            heapq.heappush(self._heap, (e.due, self._seq, e))
            self._seq += 1

    def _send_due(self, now: float) -> None:
        tb = self._tb()
        while self._heap and self._heap[0][0] <= now:
            _, _, e = heapq.heappop(self._heap)
            c = self.model.counters[e.direction]
            if self.model.in_blackout(e.direction, tb):
                c["blackout"] += 1
                continue
            if e.direction == UP:
                sock, addr = self.upstream_sock, self.upstream
            else:
                sock, addr = self.ground_sock, self.ground
            if addr is None:
                c["no_route"] += 1
                continue
            try:
                sock.sendto(e.data, addr)
            except OSError:  # a peer gone or a full buffer drops the datagram, as on UDP
                c["send_errors"] += 1
                continue
            c["sent"] += 1
            c["bytes_out"] += len(e.data)


def _directions(direction: str) -> tuple[str, ...]:
    if direction == "both":
        return DIRECTIONS
    if direction in DIRECTIONS:
        return (direction,)
    raise ValueError(f"direction {direction!r}: must be up, down or both")


def balance(counters: Mapping[str, Any], direction: str) -> int:
    """frames_in + duplicated - (everything accounted for): 0 when the counters are
    consistent (every segment sent, dropped for a reason, or still pending)."""
    c = counters[direction]
    gone = (
        c["sent"] + c["lost_bernoulli"] + c["lost_burst"] + c["blackout"] + c["no_route"]
        + c["send_errors"] + counters["pending"][direction]
    )  # fmt: skip
    return c["frames_in"] + c["duplicated"] - gone
