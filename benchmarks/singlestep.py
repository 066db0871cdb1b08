"""Single-state guidance step beside a C build of the same step, measured in one run.

Every variant computes the cycle of `guidance.scalar_step.step` on the same state:

* ``Guidance.step``: the real-time API (2-vectors in, a `Command` out);
* ``scalar_step``: the plain-float cycle alone (floats in, a tuple out);
* ``decide_0d``: the generic `decide` on plain floats (the path `Guidance.step` took before);
* ``numba``: the same plain-float source compiled by numba, called with the same floats,
  where numba is installed (it is not a dependency: this row is how that was decided);
* ``C``: benchmarks/guidance_step.c compiled here with the machine's C compiler (-O2),
  checked to give the same 30 results before any ratio is reported.

Cost is CPU time of the calling thread (so a loaded machine's preemption is not counted),
best of `rounds` interleaved rounds; the ratio is each variant's cost over C's.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import tempfile
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import guidance.scalar_step as ss

C_SOURCE = Path(__file__).with_name("guidance_step.c")


def _numba_kernel() -> Callable[..., tuple[Any, ...]] | None:
    """`scalar_step.step` compiled by numba (a private copy of the module), or None."""
    if importlib.util.find_spec("numba") is None:
        return None
    import numba

    mod = types.ModuleType("_scalar_step_numba")
    src = Path(ss.__file__).read_text(encoding="utf-8")
    exec(compile(src, ss.__file__, "exec"), mod.__dict__)
    for name in ("_power", "_power2", "_sign"):
        setattr(mod, name, numba.njit(cache=False)(getattr(mod, name)))
    return numba.njit(cache=False)(mod.step)


class CBuild:
    """benchmarks/guidance_step.c built in a temporary directory."""

    def __init__(self) -> None:
        cc = shutil.which("cc") or shutil.which("gcc")
        if cc is None:
            raise RuntimeError("no C compiler (cc/gcc) on PATH")
        self._dir = tempfile.TemporaryDirectory(prefix="tandem-cstep-")
        self.exe = Path(self._dir.name) / "guidance_step"
        cmd = [cc, "-O2", "-std=c99", "-o", str(self.exe), str(C_SOURCE), "-lm"]
        subprocess.run(cmd, check=True, capture_output=True)
        self.compiler = cc

    def run(self, params: tuple[float, ...], state: tuple[float, ...], calls: int) -> Any:
        args = [str(self.exe), str(calls), *(repr(float(x)) for x in (*params, *state))]
        out = subprocess.run(args, check=True, capture_output=True, text=True).stdout.split()
        return [float(x) for x in out[: len(ss.FIELDS)]], float(out[-1]) / 1e3  # us/call

    def close(self) -> None:
        self._dir.cleanup()


def _cpu_us(fn: Callable[[], Any], calls: int) -> float:
    clock = time.thread_time_ns
    t0 = clock()
    for _ in range(calls):
        fn()
    return (clock() - t0) / calls / 1e3


def bench(
    guidance: Any,
    args6: tuple[np.ndarray, ...],
    decide_args: tuple[Any, ...],
    decide: Callable[..., Any],
    calls: int,
    rounds: int = 7,
) -> dict[str, Any]:
    """Best-of-`rounds` CPU cost per call of every variant, and each one's ratio to C."""
    P = ss.kernel_params(guidance.plan)
    flat = tuple(float(x) for v in args6 for x in v)
    state = (*flat, float(guidance.theta_d), float(guidance.bias))
    variants: dict[str, Callable[[], Any]] = {
        "Guidance.step": lambda: guidance.step(*args6),
        "scalar_step": lambda: ss.step(P, *state),
        "decide_0d": lambda: decide(*decide_args),
    }
    notes: dict[str, str] = {}
    jit = _numba_kernel()
    if jit is not None:
        jit(P, *state)  # compile
        variants["numba"] = lambda: jit(P, *state)
    else:
        notes["numba"] = "not installed (not a dependency): row skipped"
    py = [float(x) for x in ss.step(P, *state)]
    try:
        cb: CBuild | None = CBuild()
    except (RuntimeError, subprocess.CalledProcessError, OSError) as exc:
        cb, notes["C"] = None, f"no C build: {exc}"
    best = dict.fromkeys(variants, float("inf"))
    c_best, c_same = float("inf"), None
    per = max(200, calls // rounds)
    for fn in variants.values():  # warm-up
        _cpu_us(fn, min(per, 1000))
    for _ in range(rounds):
        for name, fn in variants.items():
            best[name] = min(best[name], _cpu_us(fn, per))
        if cb is not None:
            vals, us = cb.run(P, state, 200_000)
            c_best = min(c_best, us)
            c_same = vals == py if c_same is None else c_same and vals == py
    if cb is not None:
        cb.close()
    out: dict[str, Any] = {
        "clock": "thread CPU time, best of interleaved rounds",
        "rounds": rounds,
        "calls_per_round": per,
        "us": best,
        "notes": notes,
    }
    if cb is not None:
        out["us"]["C"] = c_best
        out["c_compiler"] = cb.compiler
        out["c_equal_results"] = bool(c_same)
        out["ratio_to_c"] = {k: v / c_best for k, v in best.items()}
    out["python"] = sys.version.split()[0]
    return out
