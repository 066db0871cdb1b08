"""The shared world: N point-mass vehicles, free or rigidly coupled through one payload.

World frame: NED about the world origin, ground at z = ground_z (flat). Each step holds
every vehicle's thrust acceleration (gravity compensated; None = motors off, so gravity
acts) and integrates exactly for that held force.

Coupling "rigid" (two vehicles): the vehicles and a payload of mass m_p form one rigid
planar body at a common altitude. The payload's weight is carried at the attachment
points by the lever rule (A carries (1 - sigma) m_p, B carries sigma m_p), so the body is
a dumbbell of masses M_A, M_B joined by a massless link of length L, at A = c + r_A e and
B = c - r_B e about its centre of mass c, e = (cos xi, sin xi), r_A = M_B L / M. Each
vehicle's force F_i = M_i (a_i - k_i v_i + d_i) acts at its attachment point:
M c'' = F_A + F_B, I xi'' = r_A e x F_A - r_B e x F_B with I = M_A r_A^2 + M_B r_B^2.
The link's axial force (tension positive) is T = F_A.e - M_A (c''.e - omega^2 r_A): zero
when the two vehicles' accelerations are those of one rigid motion (allocation
consistent), never a stretch: |A - B| = r_A + r_B = L by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.80665
Vec = list[float]


@dataclass
class Start:
    """Initial world-NED position and velocity of one vehicle."""

    pos: tuple[float, float, float]
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)


class World:
    """Vehicle positions and velocities, the rigid body when coupled, and the link force."""

    def __init__(
        self,
        starts: list[Start],
        masses: list[float],
        coupling: str = "none",
        link_length: float = 2.0,
        sigma: float = 0.5,
        payload_mass: float = 1.0,
        ground_z: float = 0.0,
    ) -> None:
        if coupling not in ("none", "rigid"):
            raise ValueError(f"coupling: {coupling!r} must be 'none' or 'rigid'")
        if coupling == "rigid" and len(starts) != 2:
            raise ValueError("coupling: 'rigid' needs exactly 2 vehicles")
        self.n = len(starts)
        self.coupling = coupling
        self.ground_z = ground_z
        self.t_step = 0
        self.link_force = 0.0
        self.forces: list[Vec] = [[0.0, 0.0, 0.0] for _ in range(self.n)]
        self.acc: list[Vec] = [[0.0, 0.0, 0.0] for _ in range(self.n)]
        self.p: list[Vec] = [list(s.pos) for s in starts]
        self.v: list[Vec] = [list(s.vel) for s in starts]
        for i in range(self.n):
            if self.p[i][2] >= ground_z:
                self.p[i][2] = ground_z
                self.v[i] = [0.0, 0.0, 0.0]
        self.grounded = [self.p[i][2] >= ground_z for i in range(self.n)]
        self.mass = list(masses)
        if coupling == "rigid":
            self._init_rigid(link_length, sigma, payload_mass)

    # -- rigid body ------------------------------------------------------------------
    def _init_rigid(self, L: float, sigma: float, m_p: float) -> None:
        self.L = L
        self.sigma = sigma
        self.M_A = self.mass[0] + (1.0 - sigma) * m_p
        self.M_B = self.mass[1] + sigma * m_p
        self.M = self.M_A + self.M_B
        self.r_A = self.M_B * L / self.M
        self.r_B = self.M_A * L / self.M
        self.I = self.M_A * self.r_A**2 + self.M_B * self.r_B**2
        pa, pb = self.p
        va, vb = self.v
        self.phi = math.atan2(pa[1] - pb[1], pa[0] - pb[0])
        e = (math.cos(self.phi), math.sin(self.phi))
        # Centre of mass from the given points, then exactly L apart along e.
        c = [(self.M_A * pa[k] + self.M_B * pb[k]) / self.M for k in range(2)]
        self.c = c
        self.vc = [(self.M_A * va[k] + self.M_B * vb[k]) / self.M for k in range(2)]
        self.omega = (e[0] * (va[1] - vb[1]) - e[1] * (va[0] - vb[0])) / L
        self.z = 0.5 * (pa[2] + pb[2])
        self.vz = 0.5 * (va[2] + vb[2])
        if self.z >= self.ground_z:
            self.z, self.vz = self.ground_z, 0.0
            self.vc, self.omega = [0.0, 0.0], 0.0
        self._rigid_points()

    def _rigid_points(self) -> None:
        e = (math.cos(self.phi), math.sin(self.phi))
        ep = (-e[1], e[0])
        ra, rb, w = self.r_A, self.r_B, self.omega
        self.p[0] = [self.c[0] + ra * e[0], self.c[1] + ra * e[1], self.z]
        self.p[1] = [self.c[0] - rb * e[0], self.c[1] - rb * e[1], self.z]
        self.v[0] = [self.vc[0] + ra * w * ep[0], self.vc[1] + ra * w * ep[1], self.vz]
        self.v[1] = [self.vc[0] - rb * w * ep[0], self.vc[1] - rb * w * ep[1], self.vz]
        g = self.z >= self.ground_z
        self.grounded = [g, g]

    def momentum(self) -> tuple[float, float]:
        """Linear momentum of the coupled body (horizontal) [kg m/s]."""
        return self.M * self.vc[0], self.M * self.vc[1]

    def angular_momentum(self) -> float:
        """Angular momentum about the body's centre of mass, NED z axis [kg m^2/s]."""
        return self.I * self.omega

    # -- stepping --------------------------------------------------------------------
    def step(
        self,
        dt: float,
        thrust: list[Vec | None],
        drag: list[float],
        disturbance: list[Vec],
        ground_vel: list[tuple[float, float]] | None = None,
    ) -> None:
        """Advance dt with the given per-vehicle thrust accelerations held constant.

        ground_vel: the horizontal velocity of the ground under each vehicle (a moving
        deck, `sim_autopilot.deck`); a vehicle standing on the ground moves with it.
        None: the ground stands still everywhere."""
        net = []
        for i in range(self.n):
            a = thrust[i] if thrust[i] is not None else [0.0, 0.0, G]
            k = drag[i]
            d = disturbance[i]
            v = self.v[i]
            net.append([a[j] - k * v[j] + d[j] for j in range(3)])
        gv = ground_vel if ground_vel is not None else [(0.0, 0.0)] * self.n
        if self.coupling == "rigid":
            self._step_rigid(dt, net, gv)
        else:
            self._step_free(dt, net, gv)
        self.t_step += 1

    def _step_free(self, dt: float, net: list[Vec], gv: list[tuple[float, float]]) -> None:
        for i in range(self.n):
            a, p, v = net[i], self.p[i], self.v[i]
            self.forces[i] = [self.mass[i] * x for x in a]
            was_grounded = self.grounded[i]
            newp = [p[j] + v[j] * dt + 0.5 * a[j] * dt * dt for j in range(3)]
            newv = [v[j] + a[j] * dt for j in range(3)]
            if newp[2] >= self.ground_z:
                g = gv[i]
                if was_grounded:  # standing: carried by the ground (a deck) or still
                    newp[0], newp[1] = p[0] + g[0] * dt, p[1] + g[1] * dt
                newp[2] = self.ground_z
                newv = [g[0], g[1], 0.0]
                self.grounded[i] = True
                self.acc[i] = [0.0, 0.0, 0.0]
            else:
                self.grounded[i] = False
                self.acc[i] = list(a)
            self.p[i], self.v[i] = newp, newv

    def _step_rigid(self, dt: float, net: list[Vec], gv: list[tuple[float, float]]) -> None:
        e = (math.cos(self.phi), math.sin(self.phi))
        FA = [self.M_A * x for x in net[0]]
        FB = [self.M_B * x for x in net[1]]
        self.forces = [FA, FB]
        F = (FA[0] + FB[0], FA[1] + FB[1])
        tau = self.r_A * (e[0] * FA[1] - e[1] * FA[0]) - self.r_B * (e[0] * FB[1] - e[1] * FB[0])
        ac = [F[0] / self.M, F[1] / self.M]
        alpha = tau / self.I
        az = (FA[2] + FB[2]) / self.M
        was_grounded = self.grounded[0]
        z = self.z + self.vz * dt + 0.5 * az * dt * dt
        if z >= self.ground_z:
            # standing: the body goes with the ground under its two points (a deck), the
            # mean of the two where only one stands on it, without turning
            g = [0.5 * (gv[0][k] + gv[1][k]) for k in range(2)]
            if not was_grounded:
                self.c = [self.c[k] + self.vc[k] * dt + 0.5 * ac[k] * dt * dt for k in range(2)]
                self.phi += self.omega * dt + 0.5 * alpha * dt * dt
            else:
                self.c = [self.c[k] + g[k] * dt for k in range(2)]
            self.z, self.vz = self.ground_z, 0.0
            self.vc, self.omega = g, 0.0
            ac, alpha, az = [0.0, 0.0], 0.0, 0.0
        else:
            self.c = [self.c[k] + self.vc[k] * dt + 0.5 * ac[k] * dt * dt for k in range(2)]
            self.vc = [self.vc[k] + ac[k] * dt for k in range(2)]
            self.phi += self.omega * dt + 0.5 * alpha * dt * dt
            self.z = z
            self.vz += az * dt
        w0 = self.omega if z < self.ground_z else 0.0
        self.link_force = (
            FA[0] * e[0]
            + FA[1] * e[1]
            - self.M_A * (ac[0] * e[0] + ac[1] * e[1] - w0 * w0 * self.r_A)
        )
        if z < self.ground_z:
            self.omega += alpha * dt
        ep = (-e[1], e[0])
        w = w0  # accelerations of the attachment points at the start of the step
        self.acc[0] = [
            ac[0] + self.r_A * (alpha * ep[0] - w * w * e[0]),
            ac[1] + self.r_A * (alpha * ep[1] - w * w * e[1]),
            az,
        ]
        self.acc[1] = [
            ac[0] - self.r_B * (alpha * ep[0] - w * w * e[0]),
            ac[1] - self.r_B * (alpha * ep[1] - w * w * e[1]),
            az,
        ]
        self._rigid_points()
