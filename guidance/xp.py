"""Array namespace for the one-implementation-two-paths design.

Every law is written once against a small namespace ``xp``: numpy for a batch of runs
(arrays of shape (N,)), and `SCALAR` (the `math` module behind numpy's names) for the
real-time loop, where numpy's per-call overhead on 0-d arrays dominates (measured on this
machine: one guidance cycle took ~290 us with 0-d arrays, ~35 us on this path; see
`make bench`). `ops(*inputs)` picks the namespace: any numpy array selects `NUMPY`, plain
numbers select `SCALAR`.
Inputs on the scalar path are finite (the public entry points check).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np


def _where(cond: bool, a: float, b: float) -> float:
    return a if cond else b


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


SCALAR = SimpleNamespace(
    abs=abs,
    minimum=min,
    maximum=max,
    where=_where,
    sign=_sign,
    clip=_clip,
    log=math.log,
    exp=math.exp,
    sqrt=math.sqrt,
    hypot=math.hypot,
    arctan2=math.atan2,
    cos=math.cos,
    sin=math.sin,
    mod=lambda a, b: a % b,  # floor modulo, as numpy's mod
    vec=lambda x, y: np.array((x, y)),
    asfloat=float,
)

NUMPY = SimpleNamespace(
    abs=np.abs,
    minimum=np.minimum,
    maximum=np.maximum,
    where=np.where,
    sign=np.sign,
    clip=np.clip,
    log=np.log,
    exp=np.exp,
    sqrt=np.sqrt,
    hypot=np.hypot,
    arctan2=np.arctan2,
    cos=np.cos,
    sin=np.sin,
    mod=np.mod,
    vec=lambda x, y: np.stack(np.broadcast_arrays(x, y), axis=-1),
    asfloat=lambda x: np.asarray(x, dtype=float),
)


def ops(*xs: Any) -> SimpleNamespace:
    """`NUMPY` if any input is a numpy array, else `SCALAR` (floats, numpy scalars)."""
    for x in xs:
        if isinstance(x, np.ndarray):
            return NUMPY
    return SCALAR
