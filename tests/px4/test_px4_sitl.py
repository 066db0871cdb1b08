"""Two real PX4 SIH vehicles boot where they were placed, as SIH's ground truth shows."""

from __future__ import annotations

import math
import time

from sim_autopilot.geo import DEFAULT_ORIGIN
from sim_autopilot.px4_sitl import Px4Sitl, locate_install, place_formation

# HIL_STATE_QUATERNION carries lat/lon in 1e-7 deg: 1.1 cm north, 0.75 cm east at 47 deg N,
# and each of the two positions is rounded once.
TRUTH_RES_N = 2 * 1e-7 * math.pi / 180 * 6371000.0
TRUTH_RES_E = TRUTH_RES_N * math.cos(math.radians(DEFAULT_ORIGIN.lat_deg))


def test_two_vehicles_boot_at_the_placed_separation(px4_factory) -> None:
    """Ground truth arrives from both; their true separation is the real placement's."""
    offsets = [(0.0, 0.0), (1.5, 1.5)]
    sitl = px4_factory(offsets)
    placed = [sitl.homes[1].ned[k] - sitl.homes[0].ned[k] for k in range(2)]
    # the float32 rounding is visible: the requested 1.5 m north is not what was placed
    assert abs(placed[0] - 1.5) > 0.05
    with sitl.truth.record() as rec:
        time.sleep(1.0)
    assert {i for i, _ in rec} == {0, 1}
    a, b = sitl.truth.latest(0), sitl.truth.latest(1)
    assert a is not None and b is not None
    for s, home in ((a, sitl.homes[0]), (b, sitl.homes[1])):
        assert abs(s.ned[0] - home.ned[0]) <= TRUTH_RES_N
        assert abs(s.ned[1] - home.ned[1]) <= TRUTH_RES_E
        assert math.hypot(*s.vel_ned) < 0.05  # at rest on the ground
    measured = [b.ned[k] - a.ned[k] for k in range(2)]
    assert abs(measured[0] - placed[0]) <= TRUTH_RES_N
    assert abs(measured[1] - placed[1]) <= TRUTH_RES_E


def test_a_make_px4_sitl_build_layout_boots(px4_install, px4_instances, tmp_path) -> None:
    """A `make px4_sitl` build (bin/px4 with its px4-* command links, etc/) is started
    directly, without the px4-sitl script: made here from the installation at hand."""
    build = tmp_path / "build" / "px4_sitl_default"
    (build / "bin").mkdir(parents=True)
    (build / "bin" / "px4").symlink_to(px4_install.binary.resolve())
    commands = px4_install.root / "bin" / "commands.txt"
    names = commands.read_text().split() if commands.exists() else []
    for name in names:
        (build / "bin" / name).symlink_to("px4")
    alias = px4_install.root / "bin" / "px4-alias.sh"  # a build makes one beside px4
    if alias.exists():
        (build / "bin" / "px4-alias.sh").symlink_to(alias.resolve())
    (build / "etc").symlink_to((px4_install.root / "etc").resolve())
    install = locate_install(tmp_path)  # the PX4-Autopilot checkout above build/
    assert install.kind == "build" and install.root == build.resolve()
    homes = place_formation(DEFAULT_ORIGIN, [(0.0, 0.0)])
    sitl = Px4Sitl(install, homes, instances=px4_instances[:1], run_root=tmp_path / "run")
    with sitl:
        sitl.wait_ready(60.0)
        s = sitl.truth.latest(0)
        assert s is not None and abs(s.ned[0] - homes[0].ned[0]) <= TRUTH_RES_N
        assert sitl.alive(0)
    assert not sitl.alive(0)
