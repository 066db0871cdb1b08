"""When the world steps: real time, or lockstep with the clients' setpoints.

Real time: step k happens at wall time t0 + k dt (catching up at most `MAX_BURST` steps,
then re-basing, so a stalled process does not fast-forward).

Lockstep: the world steps as soon as every *participant* is released (see the handshake
in `sim_autopilot/__init__.py`); with no participants it steps at real-time pace; when
participants stay unreleased for `timeout` of wall time it steps anyway and then keeps
real-time pace ("stalled") until a step is released normally again.
"""

from __future__ import annotations

MAX_BURST = 10


class StepClock:
    """Wall-clock side of the step decision (the world's time is steps x dt)."""

    def __init__(self, dt_s: float, lockstep: bool, timeout_s: float) -> None:
        self.dt = dt_s
        self.lockstep = lockstep
        self.timeout = timeout_s
        self.t0 = 0.0
        self.k = 0
        self.last_step_wall = 0.0
        self.stalled = False
        self.stalls = 0

    def start(self, now: float) -> None:
        self.t0 = now
        self.k = 0
        self.last_step_wall = now

    def wait(self, now: float, participants: bool) -> float:
        """Seconds until the next step could be due (for select)."""
        if not self.lockstep:
            return max(0.0, self.t0 + (self.k + 1) * self.dt - now)
        limit = self.timeout if participants and not self.stalled else self.dt
        return max(0.0, self.last_step_wall + limit - now)

    def due(self, now: float, participants: bool, released: bool) -> int:
        """How many steps to take now."""
        if not self.lockstep:
            n = int((now - self.t0) / self.dt) - self.k
            if n > MAX_BURST:
                self.t0 = now - (self.k + 1) * self.dt
                n = 1
            return max(0, n)
        elapsed = now - self.last_step_wall
        if participants and released:
            self.stalled = False
            return 1
        if participants and not self.stalled:
            if elapsed >= self.timeout:
                self.stalled = True
                self.stalls += 1
                return 1
            return 0
        return 1 if elapsed >= self.dt else 0

    def stepped(self, now: float) -> None:
        self.k += 1
        self.last_step_wall = now
