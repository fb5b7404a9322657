"""The LiDAR's blind zone: which space near the robot the sensor cannot observe.

Sensor model (the ``sensor`` settings section, :class:`~g2nav_safe.config.SensorSettings`):
the LiDAR origin is ``H = mount_height_m`` above flat ground ``z = 0``, at ``mount_x_m``
ahead of the robot origin, and it fires beams at every elevation ``e`` in
``[lowest_elevation_deg, highest_elevation_deg]`` and every azimuth (360 degrees, as the
Mid-360's non-repetitive pattern fills it over a few frames). Write ``tl = tan(lowest)``
and ``th = tan(highest)``. A beam of elevation ``e`` is at height ``H + r*tan(e)`` at
horizontal distance ``r`` from the sensor, so at distance ``r`` the beams cover exactly
the heights ``[H + r*tl, H + r*th]`` (:func:`beam_heights`).

A vertical obstacle whose height band ``[z_lo, z_hi]`` stands at horizontal distance
``r`` is observable (some beam meets it, occlusion aside) exactly when the two intervals
overlap (:func:`observable`):

* below the lowest beam: an obstacle standing on the ground (``z_lo = 0``) of height
  ``h < H`` is seen only from ``r >= (H - h) / (-tl)``: :func:`blind_radius` (3.26 m for
  ``h = 0.05`` m with the default 0.45 m mount and -7 degrees; the ground itself, ``h = 0``,
  first at 3.66 m). Inside that radius a low obstacle is invisible;
* above the highest beam: an overhang whose underside is at ``z_lo > H`` is seen only
  from ``r >= (z_lo - H) / th``: :func:`blind_radius_above` (0.2 m for a shelf at 0.7 m);
* the beams end on the ground: with ``th < 0`` every beam is at the ground by
  ``r = H / (-th)``; that case is handled but the Mid-360 (``th > 0``) never meets it.

The same intervals decide clearing: a beam that returns at horizontal distance ``g``
crossed every column ``r < g`` at the height ``H + r*tan(e)`` and proves that column free
at that height (:func:`ray_clears`). A ground-standing obstacle taller than ``h`` in a
column is crossed below its top only by a beam that meets it, so no such beam can
return beyond it; and inside :func:`blind_radius` no beam comes below ``h`` at all. Hence
an obstacle taller than ``h`` that was observed once stays in an obstacle memory that is
cleared only by rays (``g2nav_safe.memory``) until a ray really passes where it stood:
``proofs/blind_zone.py`` proves these statements with z3 on the formulas below.

Every formula is plain arithmetic with an ``ops`` backend for the logic (``and_``,
``branch``; :data:`NUMERIC_OPS` for numbers and arrays, :class:`proofs.core.Z3Ops` for
the proofs), as the reflex zone's are.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import SensorSettings
from g2nav_safe.errors import InputError

__all__ = [
    "FREE",
    "NUMERIC_OPS",
    "OBSTACLE",
    "PERSON_LABELS",
    "UNKNOWN",
    "BlindZone",
    "CellMemory",
    "beam_heights",
    "blind_radius",
    "blind_radius_above",
    "footprint_discs",
    "observable",
    "people_footprints",
    "ray_clears",
    "top_edge_tan",
]

#: :meth:`CellMemory.cell_state` codes: never observed, seen free, remembered obstacle
UNKNOWN, FREE, OBSTACLE = 0, 1, 2


@runtime_checkable
class CellMemory(Protocol):
    """What the blind-zone guard needs of the obstacle memory (``g2nav_safe.memory``).

    Attributes:
        resolution_m: edge of one memory cell [m].
    """

    resolution_m: float

    def cell_state(self, xy_robot: NDArray[np.float64]) -> NDArray[np.int8]:
        """``(K,)`` :data:`UNKNOWN` / :data:`FREE` / :data:`OBSTACLE` of the cells holding ``(K, 2)``
        points of the current robot frame."""
        ...

    def mark_free_disc(self, center_xy_odom: NDArray[np.float64], radius_m: float) -> None:
        """Mark the cells within ``radius_m`` of ``center_xy_odom`` (odom frame) as seen free."""
        ...


class _ScalarOps:
    """The logic the formulas need, on numbers and numpy arrays (``branch`` on a scalar condition)."""

    @staticmethod
    def and_(*terms: Any) -> Any:
        return np.logical_and.reduce([np.asarray(t) for t in terms]) if len(terms) > 1 else terms[0]

    @staticmethod
    def branch(cond: Any, then: Any, else_: Any) -> Any:
        return then() if cond else else_()


#: the numeric backend of the formulas below
NUMERIC_OPS = _ScalarOps()


# --- the pure formulas -------------------------------------------------------------------------------------

def beam_heights(r: Any, mount_height_m: Any, tan_lowest: Any, tan_highest: Any) -> tuple[Any, Any]:
    """``(lowest, highest)`` height [m] the beams reach at horizontal distance ``r`` from the sensor."""
    return mount_height_m + r * tan_lowest, mount_height_m + r * tan_highest


def blind_radius(h: Any, mount_height_m: Any, tan_lowest: Any, ops: Any = NUMERIC_OPS) -> Any:
    """Horizontal distance from the sensor [m] inside which a ground-standing obstacle of height ``h``
    is below every beam: ``(H - h) / (-tl)``, for a lowest beam pointing down (``tl < 0``).

    0 for ``h >= H`` (the horizontal beam or one below it meets it everywhere). The exact
    boundary: the lowest beam is at or below ``h`` at ``r >= 0`` iff ``r >= blind_radius(h)``
    (proved in ``proofs/blind_zone.py``). With no beam pointing down (``tl >= 0``) the radius of
    an obstacle lower than the sensor is infinite: :meth:`BlindZone.radius_m` says so.
    """
    return ops.branch(h >= mount_height_m, lambda: 0.0, lambda: (mount_height_m - h) / (0.0 - tan_lowest))


def blind_radius_above(z_lo: Any, mount_height_m: Any, tan_highest: Any, ops: Any = NUMERIC_OPS) -> Any:
    """Horizontal distance from the sensor [m] inside which an overhang with its underside at ``z_lo``
    is above every beam: ``(z_lo - H) / th``, for a highest beam pointing up (``th > 0``); 0 for
    ``z_lo <= H``. (:meth:`BlindZone.radius_above_m`: infinite when no beam points up.)"""
    return ops.branch(z_lo <= mount_height_m, lambda: 0.0, lambda: (z_lo - mount_height_m) / tan_highest)


def observable(r: Any, z_lo: Any, z_hi: Any, mount_height_m: Any, tan_lowest: Any, tan_highest: Any,
               ops: Any = NUMERIC_OPS) -> Any:
    """Some beam passes through the height band ``[z_lo, z_hi]`` at horizontal distance ``r``:
    ``H + r*tl <= z_hi`` and ``H + r*th >= z_lo`` (occlusion and the range limit aside)."""
    low, high = beam_heights(r, mount_height_m, tan_lowest, tan_highest)
    return ops.and_(low <= z_hi, high >= z_lo)


def top_edge_tan(r: Any, z_lo: Any, z_hi: Any, mount_height_m: Any, tan_lowest: Any, tan_highest: Any,
                 ops: Any = NUMERIC_OPS) -> Any:
    """For an :func:`observable` band at ``r > 0``: the tangent of one beam that meets it.

    The beam aimed at the band's nearest edge, clipped into the field of view: ``(z_hi - H)/r``
    for a band below the sensor, ``(z_lo - H)/r`` above it, the horizontal beam for a band
    around the sensor's height, then clipped to ``[tl, th]``.
    """
    aim = ops.branch(z_hi < mount_height_m, lambda: (z_hi - mount_height_m) / r,
                     lambda: ops.branch(z_lo > mount_height_m, lambda: (z_lo - mount_height_m) / r, lambda: 0.0))
    return ops.branch(aim < tan_lowest, lambda: tan_lowest,
                      lambda: ops.branch(aim > tan_highest, lambda: tan_highest, lambda: aim))


def ray_clears(r: Any, return_r: Any, tan_e: Any, z_lo: Any, z_hi: Any, mount_height_m: Any,
               ops: Any = NUMERIC_OPS) -> Any:
    """A beam of tangent ``tan_e`` that returned at horizontal distance ``return_r`` proves the column at
    ``r`` free within ``[z_lo, z_hi]``: it passed there (``0 <= r < return_r``) at a height in that band."""
    z = mount_height_m + r * tan_e
    return ops.and_(r >= 0.0, r < return_r, z >= z_lo, z <= z_hi)


# --- the sensor's blind zone, numerically -------------------------------------------------------------------



class BlindZone(NamedTuple):
    """The blind zone of one sensor model, in the robot frame.

    Attributes:
        mount_height_m: sensor height ``H`` [m].
        mount_x_m: sensor position ahead of the robot origin [m].
        tan_lowest: ``tan`` of the lowest beam's elevation.
        tan_highest: ``tan`` of the highest beam's elevation.
        range_max_m: longest measurable range [m].
    """

    mount_height_m: float
    mount_x_m: float
    tan_lowest: float
    tan_highest: float
    range_max_m: float

    @classmethod
    def from_settings(cls, sensor: SensorSettings) -> BlindZone:
        """The blind zone of the ``sensor`` settings section."""
        return cls(sensor.mount_height_m, sensor.mount_x_m, math.tan(math.radians(sensor.lowest_elevation_deg)),
                   math.tan(math.radians(sensor.highest_elevation_deg)), sensor.range_max_m)

    def radius_m(self, height_m: float) -> float:
        """:func:`blind_radius` of a ground-standing obstacle ``height_m`` tall [m], from the sensor."""
        _check_height("height_m", height_m)
        if self.tan_lowest >= 0.0 and height_m < self.mount_height_m:
            return math.inf  # no beam points down
        return float(blind_radius(float(height_m), self.mount_height_m, self.tan_lowest, NUMERIC_OPS))

    def radius_above_m(self, underside_m: float) -> float:
        """:func:`blind_radius_above` of an overhang with its underside at ``underside_m`` [m], from the sensor."""
        _check_height("underside_m", underside_m)
        if self.tan_highest <= 0.0 and underside_m > self.mount_height_m:
            return math.inf  # no beam points up
        return float(blind_radius_above(float(underside_m), self.mount_height_m, self.tan_highest, NUMERIC_OPS))

    @property
    def ground_radius_m(self) -> float:
        """Where the lowest beam meets the ground [m] from the sensor (:func:`blind_radius` of ``h = 0``)."""
        return self.radius_m(0.0)

    def sensor_distance(self, xy_robot: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(K,)`` horizontal distances [m] of ``(K, 2)`` robot-frame points from the sensor."""
        xy = _points(xy_robot)
        return np.hypot(xy[:, 0] - self.mount_x_m, xy[:, 1])

    def observable(self, xy_robot: NDArray[np.float64], z_lo: float, z_hi: float) -> NDArray[np.bool_]:
        """``(K,)``: from the current pose some beam passes through the band ``[z_lo, z_hi]`` above each of
        ``(K, 2)`` robot-frame points, within the sensor's range (occlusion not considered).

        Range: the beam of :func:`top_edge_tan` (the least steep one that meets the band) must
        return within ``range_max_m``: ``r * sqrt(1 + t^2) <= range_max``.

        Raises:
            InputError: not an ``(K, 2)`` array, or a non-finite or inverted band.
        """
        _check_height("z_lo", z_lo)
        _check_height("z_hi", z_hi)
        if z_hi < z_lo:
            raise InputError("z_hi", f"a height >= z_lo ({z_lo})", f"got {z_hi!r}")
        r = self.sensor_distance(xy_robot)
        seen = np.asarray(observable(r, float(z_lo), float(z_hi), self.mount_height_m, self.tan_lowest,
                                     self.tan_highest, NUMERIC_OPS), dtype=bool)
        safe_r = np.where(r > 0.0, r, 1.0)
        aim = np.where(z_hi < self.mount_height_m, (z_hi - self.mount_height_m) / safe_r,
                       np.where(z_lo > self.mount_height_m, (z_lo - self.mount_height_m) / safe_r, 0.0))
        t = np.clip(aim, self.tan_lowest, self.tan_highest)  # top_edge_tan, elementwise
        return seen & (r * np.sqrt(1.0 + t * t) <= self.range_max_m)

    def in_blind_disc(self, xy_robot: NDArray[np.float64], height_m: float) -> NDArray[np.bool_]:
        """``(K,)``: a ground-standing obstacle ``height_m`` tall at each point is below every beam now."""
        return self.sensor_distance(xy_robot) < self.radius_m(height_m)


def _check_height(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(float(value)):
        raise InputError(name, "a finite height [m]", f"got {value!r}")


def _points(xy: Any) -> NDArray[np.float64]:
    pts = np.asarray(xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError("xy_robot", "a (K, 2) array of x, y [m]", f"shape {pts.shape}")
    return pts


# --- what tracked people vouch for ----------------------------------------------------------------------------

#: the tracked-object labels whose footprint vouches for the ground (a person does not walk through a box)
PERSON_LABELS = frozenset({"person"})


def people_footprints(objects: Any, stamp_s: float, shrink_m: float, max_radius_m: float, clearance_m: float = 0.0,
                      min_body_radius_m: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(centres (K, 2), radii (K,))``: the discs of ground that the tracked people of one perception
    result stand on, robot frame at ``stamp_s``; they count as seen free at ``stamp_s``.

    The assumption (README, "Sensor assumptions and the blind zone"): a person's feet are on the
    floor and a person does not stand inside a box, a stump or a hole, so the ground under a person
    holds no obstacle at the time they stand there; and a walking person keeps ``clearance_m``
    between their body and an obstacle on the floor (``blind_zone.people_vouch_clearance_m``).
    Only objects that vouch are used:
    the label is ``person`` (:data:`PERSON_LABELS`; bags and other objects never vouch), the
    track was updated by this frame (``stamp_s`` equal to the result's; a coasting track
    does not vouch), and the position and radius are finite with a radius > 0. The disc is the
    person's radius (at least ``min_body_radius_m``: a person's body is at least that wide, while
    a radius measured on the visible side of a person comes out short) plus ``clearance_m`` less
    ``shrink_m`` (the tracker's position error), at most ``max_radius_m``; a disc of radius <= 0
    vouches for nothing. Malformed objects are skipped.
    """
    items = []
    for obj in objects or ():
        try:
            if getattr(obj, "label", None) not in PERSON_LABELS:
                continue
            stamp = getattr(obj, "stamp_s", None)
            if stamp is None or float(stamp) != float(stamp_s):  # NaN too
                continue
            items.append((obj.position, obj.radius_m, 0.0, False))
        except (TypeError, ValueError, AttributeError):
            continue
    return _discs(items, shrink_m, max_radius_m, clearance_m, min_body_radius_m)


def footprint_discs(footprints: Any, shrink_m: float, max_radius_m: float, clearance_m: float = 0.0,
                    min_body_radius_m: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(centres (K, 2), radii (K,))``: the discs of ground that the people of a perception result's
    ``footprints`` stand on (:class:`~g2nav_safe.perception.types.PersonFootprint`: position, radius,
    position sigma; robot frame), as :func:`people_footprints` draws them from tracked objects, but with
    each position's own uncertainty: the disc is the radius (at least ``min_body_radius_m``) plus
    ``clearance_m`` less the larger of ``shrink_m`` and twice ``sigma_m``, at most ``max_radius_m``. So a
    person predicted through a moment of occlusion vouches for less the longer they are hidden, and
    for nothing once twice their uncertainty exceeds body and clearance. A footprint ``on_surface`` (a
    point of a partly hidden person's visible surface, which lies within the body's radius of the
    centre) vouches for ``clearance_m`` less the same shrink about that point, with no body radius: that
    disc lies inside the person's body-and-clearance disc. Malformed entries are skipped.
    """
    items = []
    for fp in footprints or ():
        try:
            items.append((fp.position, fp.radius_m, fp.sigma_m, bool(getattr(fp, "on_surface", False))))
        except (TypeError, ValueError, AttributeError):
            continue
    return _discs(items, shrink_m, max_radius_m, clearance_m, min_body_radius_m)


def _discs(items: Any, shrink_m: float, max_radius_m: float, clearance_m: float, min_body_radius_m: float
           ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The discs of :func:`people_footprints` and :func:`footprint_discs` from ``(position, radius, sigma,
    on_surface)`` items; malformed or empty ones are skipped."""
    centres: list[NDArray[np.float64]] = []
    radii: list[float] = []
    for position, radius, sigma_m, surface in items:
        try:
            p = np.asarray(position, dtype=float).reshape(-1)
            r, sigma = float(radius), float(sigma_m)
        except (TypeError, ValueError):
            continue
        if (p.shape != (2,) or not np.isfinite(p).all() or not math.isfinite(r) or (r <= 0.0 and not surface)
                or not math.isfinite(sigma) or sigma < 0.0):
            continue
        body = 0.0 if surface else max(r, float(min_body_radius_m))
        r = min(body + float(clearance_m) - max(float(shrink_m), 2.0 * sigma), float(max_radius_m))
        if r <= 0.0:
            continue
        centres.append(p)
        radii.append(r)
    if not centres:
        return np.zeros((0, 2)), np.zeros(0)
    return np.vstack(centres), np.asarray(radii, dtype=float)
