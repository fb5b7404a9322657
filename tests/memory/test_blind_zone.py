"""The LiDAR's blind zone (g2nav_safe.memory.blind_zone): radii, observability, clearing, against
the simulated LiDAR's own rays."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from g2nav_safe.config import SensorSettings
from g2nav_safe.errors import InputError
from g2nav_safe.memory.blind_zone import (
    BlindZone,
    blind_radius,
    observable,
    ray_clears,
    top_edge_tan,
)
from g2nav_safe.sim.lidar import HIT_GROUND, HIT_STATIC, cast_rays
from g2nav_safe.sim.world import Post, World

DEFAULT = BlindZone.from_settings(SensorSettings())
TAN7 = math.tan(math.radians(7.0))


def test_the_default_mid360_mount_has_the_documented_radii():
    assert DEFAULT.radius_m(0.05) == pytest.approx(0.40 / TAN7) == pytest.approx(3.258, abs=1e-3)
    assert DEFAULT.radius_m(0.15) == pytest.approx(0.30 / TAN7) == pytest.approx(2.443, abs=1e-3)
    assert DEFAULT.ground_radius_m == pytest.approx(0.45 / TAN7) == pytest.approx(3.665, abs=1e-3)
    assert DEFAULT.radius_m(0.45) == 0.0 and DEFAULT.radius_m(1.0) == 0.0
    # a table top 0.7 m up is above the 52 degree beam only within 0.2 m of the sensor
    assert DEFAULT.radius_above_m(0.7) == pytest.approx(0.25 / math.tan(math.radians(52.0)))
    assert DEFAULT.radius_above_m(0.4) == 0.0


def test_the_radius_shrinks_as_the_obstacle_grows_and_no_downward_beam_means_blind_everywhere():
    radii = [DEFAULT.radius_m(h) for h in np.linspace(0.0, 0.45, 10)]
    assert all(a > b for a, b in itertools.pairwise(radii))
    level = BlindZone.from_settings(SensorSettings(lowest_elevation_deg=0.0))
    assert level.radius_m(0.2) == math.inf and level.radius_m(0.45) == 0.0


def test_the_blind_radius_is_measured_from_the_sensor_not_the_robot_centre():
    ahead = BlindZone.from_settings(SensorSettings(mount_x_m=0.3))
    pts = np.array([[0.3 + 3.2, 0.0], [0.3 + 3.3, 0.0], [0.3 - 3.3, 0.0], [3.3, 0.0]])
    assert ahead.in_blind_disc(pts, 0.05).tolist() == [True, False, False, True]


@pytest.mark.parametrize("band", [(0.0, 0.05), (0.0, 0.15), (0.0, 0.3), (0.4, 0.7), (0.6, 0.9), (1.0, 1.8)])
def test_observable_is_exactly_whether_some_beam_of_the_field_of_view_crosses_the_band(band):
    z_lo, z_hi = band
    elevations = np.radians(np.linspace(-7.0, 52.0, 20001))
    rs = np.linspace(0.0, 6.0, 241)
    pts = np.column_stack([rs, np.zeros_like(rs)])
    got = DEFAULT.observable(pts, z_lo, z_hi)
    heights = 0.45 + rs[:, None] * np.tan(elevations)[None, :]
    brute = ((heights >= z_lo - 1e-9) & (heights <= z_hi + 1e-9)).any(axis=1)
    assert got.tolist() == brute.tolist()
    assert got.any()


def test_observable_needs_the_range():
    short = BlindZone.from_settings(SensorSettings(range_max_m=5.0))
    pts = np.array([[4.0, 0.0], [10.0, 0.0]])
    assert short.observable(pts, 0.0, 1.0).tolist() == [True, False]


def test_the_beam_aimed_at_the_top_edge_meets_every_observable_band():
    rng = np.random.default_rng(4)
    tl, th = DEFAULT.tan_lowest, DEFAULT.tan_highest
    for _ in range(500):
        r = float(rng.uniform(0.01, 8.0))
        z_lo = float(rng.uniform(0.0, 2.0))
        z_hi = z_lo + float(rng.uniform(0.0, 1.0))
        if observable(r, z_lo, z_hi, 0.45, tl, th):
            t = top_edge_tan(r, z_lo, z_hi, 0.45, tl, th)
            assert tl <= t <= th
            assert z_lo - 1e-12 <= 0.45 + r * t <= z_hi + 1e-12


def test_a_ray_clears_a_column_only_where_it_passed_before_its_return_within_the_band():
    t = -TAN7  # the lowest beam: ground at 3.665 m
    g = 0.45 / TAN7
    assert ray_clears(3.4, g, t, 0.0, 0.05, 0.45)           # at 3.4 m it is 0.03 m up
    assert not ray_clears(3.0, g, t, 0.0, 0.05, 0.45)       # at 3.0 m it is 0.08 m up: above the band
    assert not ray_clears(3.7, g, t, 0.0, 0.05, 0.45)       # beyond its return
    assert not ray_clears(-0.1, g, t, 0.0, 0.05, 0.45)


@pytest.mark.parametrize("height", [0.05, 0.15, 0.3])
def test_the_simulated_lidar_sees_a_low_post_exactly_beyond_the_blind_radius(height):
    """A thin post ``height`` tall straight ahead: the lowest beam meets it from the blind radius on."""
    lo = math.radians(-7.0)
    direction = np.array([[math.cos(lo), 0.0, math.sin(lo)]])
    r_b = DEFAULT.radius_m(height)
    for gap, seen in ((-0.05, False), (0.05, True)):
        x = r_b + gap
        world = World(posts=(Post((x + 0.02, 0.0), 0.02, 0.0, height),))
        _, code = cast_rays(world, None, np.array([0.0, 0.0, 0.45]), direction, 40.0)
        assert (int(code[0]) == HIT_STATIC) == seen, (height, gap, int(code[0]))
        assert seen or int(code[0]) == HIT_GROUND
        assert bool(DEFAULT.observable(np.array([[x, 0.0]]), 0.0, height)[0]) == seen


def test_blind_radius_works_on_symbolic_style_scalars_and_refuses_bad_heights():
    assert blind_radius(0.05, 0.45, -TAN7) == pytest.approx(DEFAULT.radius_m(0.05))
    with pytest.raises(InputError, match="height_m"):
        DEFAULT.radius_m(float("nan"))
    with pytest.raises(InputError, match="z_hi"):
        DEFAULT.observable(np.zeros((1, 2)), 0.5, 0.1)
    with pytest.raises(InputError, match="xy_robot"):
        DEFAULT.observable(np.zeros((3,)), 0.0, 0.1)


# --- what tracked people vouch for ------------------------------------------------------------------------

def test_people_footprints_keeps_only_people_of_this_frame_with_the_documented_disc():
    from g2nav_safe.memory.blind_zone import people_footprints
    from g2nav_safe.types import TrackedObject

    def obj(label, stamp=1.0, pos=(2.0, 0.5), radius=0.25):
        return TrackedObject(1, np.array(pos, dtype=float), np.zeros(2), radius, None, label, stamp_s=stamp)

    objs = [obj("person"), obj("bag"), obj("person", stamp=0.9), obj("person", pos=(np.nan, 0.0)),
            obj("person", radius=0.04), obj("person", pos=(-1.0, 3.0), radius=2.0), "not an object"]
    centres, radii = people_footprints(objs, 1.0, shrink_m=0.05, max_radius_m=0.5, clearance_m=0.2)
    assert centres.tolist() == [[2.0, 0.5], [2.0, 0.5], [-1.0, 3.0]]
    assert radii == pytest.approx([0.4, 0.19, 0.5])  # radius + 0.2 - 0.05; the wide one capped
    # without the clearance a 0.04 m "person" is narrower than the tracker's error: nothing
    centres, radii = people_footprints([obj("person", radius=0.04)], 1.0, 0.05, 0.5)
    assert centres.shape == (0, 2) and radii.shape == (0,)
    assert people_footprints((), 1.0, 0.05, 0.5)[0].shape == (0, 2)
    # the body-width assumption: a radius measured short is taken as at least min_body_radius_m
    _, radii = people_footprints([obj("person", radius=0.18), obj("person", radius=0.3)], 1.0, 0.05, 0.5,
                                 clearance_m=0.2, min_body_radius_m=0.25)
    assert radii == pytest.approx([0.4, 0.45])


def test_footprint_discs_shrink_by_twice_each_positions_sigma():
    """Perception's own people (PerceptionResult.footprints): the disc shrinks by max(shrink, 2 sigma),
    so a person predicted through an occlusion vouches for less, and for nothing once 2 sigma exceeds
    body + clearance; malformed entries are skipped."""
    from g2nav_safe.memory.blind_zone import footprint_discs
    from g2nav_safe.perception.types import PersonFootprint

    fps = [PersonFootprint((2.0, 0.5), 0.2, 0.01), PersonFootprint((3.0, 0.0), 0.25, 0.1),
           PersonFootprint((4.0, 0.0), 0.25, 0.3), PersonFootprint((np.nan, 0.0), 0.25, 0.0),
           PersonFootprint((5.0, 0.0), 0.25, -1.0), "not a footprint"]
    centres, radii = footprint_discs(fps, shrink_m=0.05, max_radius_m=0.5, clearance_m=0.25, min_body_radius_m=0.25)
    assert centres.tolist() == [[2.0, 0.5], [3.0, 0.0]]
    assert radii == pytest.approx([0.45, 0.3])  # 0.25 + 0.25 - 0.05; 0.25 + 0.25 - 0.2; sigma 0.3: nothing
    assert footprint_discs((), 0.05, 0.5)[0].shape == (0, 2)
