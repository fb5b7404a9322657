"""Social term ``C_obj`` of the costmap (paper eq. 2-3): scored, velocity-aware Gaussians.

For every tracked object ``j`` with position ``p_j`` [m], velocity ``v_j`` [m/s],
speed ``s = |v_j|`` and social score ``S_j`` (``obj.score``, or ``default_score`` when
the object has not been analysed yet; always clipped into ``[score_min, score_max]``):

.. math::

    C_{obj}(x) = \\operatorname{clip}\\Big(\\sum_j S_j\\, g_j(x),\\ s_{min},\\ s_{max}\\Big)

``g_j`` is an unnormalised elliptical Gaussian (peak 1) whose axes follow the velocity
direction ``u = v_j / s``:

* along-track ("front") sigma ``sigma_a = sigma_front_m + sigma_front_gain_s * s`` [m],
* cross-track ("side") sigma ``sigma_b = sigma_side_m + sigma_side_gain_s * s`` [m],

so the spread ahead grows with speed faster than the spread to the side. The centre is
``c_j = p_j + lead_time_s * v_j`` (where the person is about to be) for ``S_j >= 0``;
for a *leader* (``S_j < 0``, a person walking our way that the robot may follow) it is
``c_j = p_j - leader_trail_s * v_j``: an attractive trail behind the leader, stretched
along ``-v_j``.

Tracker glitches: speeds above ``MAX_TRACK_SPEED_MPS`` are clipped to it and coordinates
to ``+-POSITION_LIMIT_M``; non-finite values raise ``InputError`` (see :func:`social_layer`).

Still objects: below ``STILL_SPEED_MPS`` the heading of a track is noise, so the ellipse
is blended towards a circle: ``sigma_a = sigma_b + min(1, s / STILL_SPEED_MPS) *
(sigma_front - sigma_b)``. At rest the Gaussian is round with ``sigma_side_m``; from
``STILL_SPEED_MPS`` on the formulas above hold exactly; in between the shape is
continuous in ``v``, so the costmap does not flicker with a noisy speed estimate.

Each Gaussian is evaluated only inside its ``WINDOW_SIGMAS`` Mahalanobis ellipse and is
shifted so it reaches exactly 0 on that ellipse (continuous, peak still 1)::

    g = max(0, exp(-q/2) - exp(-W^2/2)) / (1 - exp(-W^2/2)),   q = (a/sigma_a)^2 + (b/sigma_b)^2

The object's body is not drawn here: the LiDAR obstacle term covers what is physically
there, this term only adds (or, for leaders, lowers) social cost around it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from g2nav_safe.config import CostmapSettings
from g2nav_safe.costmap.ops import NUMPY_OPS
from g2nav_safe.errors import InputError
from g2nav_safe.types import FloatArray

#: Speed [m/s] from which a track's heading is trusted and the ellipse is fully anisotropic.
STILL_SPEED_MPS: float = 0.2

#: Half-width of each Gaussian's evaluation window, in sigmas (Mahalanobis radius).
WINDOW_SIGMAS: float = 3.5

#: Track speeds above this [m/s] are tracker glitches; they are clipped to it (the ellipse
#: then spans the whole grid: more caution, never a crash or a NaN).
MAX_TRACK_SPEED_MPS: float = 50.0

#: Object coordinates are clipped to +-this [m] (far off any grid) so cell arithmetic stays finite.
POSITION_LIMIT_M: float = 1e6

_TAIL = math.exp(-0.5 * WINDOW_SIGMAS ** 2)
_TAIL32 = np.float32(_TAIL)


def effective_score(score: float | None, settings: CostmapSettings) -> float:
    """Social score used by the costmap: the default for ``None``, then clipped to range."""
    raw = settings.default_score if score is None else float(score)
    return float(min(max(raw, settings.score_min), settings.score_max))


def gaussian_sigmas(speed_mps: Any, settings: CostmapSettings) -> tuple[Any, Any]:
    """``(sigma_along, sigma_side)`` [m] of an object moving at ``speed_mps`` [m/s]; elementwise."""
    side = settings.sigma_side_m + settings.sigma_side_gain_s * speed_mps
    front = settings.sigma_front_m + settings.sigma_front_gain_s * speed_mps
    alpha = np.minimum(1.0, speed_mps / STILL_SPEED_MPS)
    return side + alpha * (front - side), side


def gaussian_centre(position: FloatArray, velocity: FloatArray, score: Any,
                    settings: CostmapSettings) -> FloatArray:
    """Centre [m] of the Gaussian: ahead by ``lead_time_s * v`` or, for a leader, behind by
    ``leader_trail_s * v``. ``position``/``velocity`` are ``(..., 2)``, ``score`` ``(...)``."""
    shift = np.where(np.asarray(score) < 0.0, -settings.leader_trail_s, settings.lead_time_s)
    return position + shift[..., None] * velocity


def truncated_gaussian(q: Any, ops: Any = NUMPY_OPS) -> Any:
    """Peak-1 Gaussian of the squared Mahalanobis distance ``q``, exactly 0 for
    ``q >= WINDOW_SIGMAS**2``; values in [0, 1]."""
    return ops.maximum(ops.exp(-0.5 * q) - _TAIL, 0.0) / (1.0 - _TAIL)


def clip_score(value: Any, settings: CostmapSettings, ops: Any = NUMPY_OPS) -> Any:
    """``value`` clipped into ``[score_min, score_max]``: the scores, and the summed ``C_obj``."""
    return ops.clip(value, settings.score_min, settings.score_max)


def _object_arrays(objects: Sequence[Any], settings: CostmapSettings
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Positions ``(A, 2)``, velocities ``(A, 2)`` and effective scores ``(A,)``.

    Raises:
        InputError: naming ``objects[i].<field>`` for a missing, misshapen or non-finite value.
    """
    try:
        objects = list(objects)
    except TypeError as exc:
        raise InputError("objects", "a sequence of TrackedObject", str(exc)) from exc
    n = len(objects)
    if n == 0:
        empty = np.empty((0, 2))
        return empty, empty, np.empty(0)
    try:
        pos = np.array([o.position for o in objects], dtype=np.float64)
        vel = np.array([o.velocity for o in objects], dtype=np.float64)
        raw = [o.score for o in objects]
        scores = np.array([settings.default_score if s is None else s for s in raw],
                          dtype=np.float64)
        ok = (pos.shape == (n, 2) and vel.shape == (n, 2) and scores.shape == (n,)
              and bool(np.isfinite(pos).all() and np.isfinite(vel).all()
                       and np.isfinite(scores).all()))
    except (AttributeError, TypeError, ValueError):
        ok = False
    if not ok:
        _raise_for_bad_object(objects)
    pos = np.clip(pos, -POSITION_LIMIT_M, POSITION_LIMIT_M)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    too_fast = speed > MAX_TRACK_SPEED_MPS
    if too_fast.any():
        vel = vel.copy()
        vel[too_fast] *= (MAX_TRACK_SPEED_MPS / speed[too_fast])[:, None]
    return pos, vel, clip_score(scores, settings)


def _raise_for_bad_object(objects: Sequence[Any]) -> None:
    """Slow path: find the first bad object and raise an InputError naming it."""
    for i, o in enumerate(objects):
        for name in ("position", "velocity"):
            try:
                v = np.asarray(getattr(o, name), dtype=np.float64)
            except (AttributeError, TypeError, ValueError) as exc:
                raise InputError(f"objects[{i}].{name}", "a finite (2,) array [m, m/s]", str(exc)) from exc
            if v.shape != (2,) or not np.isfinite(v).all():
                raise InputError(f"objects[{i}].{name}", "a finite (2,) array", f"got {v!r}")
        try:
            s = o.score
            finite = s is None or math.isfinite(float(s))
        except (AttributeError, TypeError, ValueError) as exc:
            raise InputError(f"objects[{i}].score", "a finite number or None", str(exc)) from exc
        if not finite:
            raise InputError(f"objects[{i}].score", "a finite number or None", f"got {s!r}")
    raise InputError("objects", "a sequence of TrackedObject")  # pragma: no cover - defensive


class SocialLayer:
    """``C_obj`` on one grid geometry, keeping its scratch memory between cycles.

    Objects are grouped by window size and each group is evaluated in one vectorised pass
    over its windows (padded to the group's largest; the padding is computed and
    discarded); each window is then added into the grid by slicing. The reused scratch
    buffer avoids page-faulting fresh memory every cycle.

    Args:
        settings: costmap settings (sigmas, gains, lead/trail times, score range).
        origin_xy: lower-left corner of cell ``[0, 0]`` [m].
        resolution_m: cell size [m].
        shape: ``(ny, nx)``.
    """

    def __init__(self, settings: CostmapSettings, origin_xy: tuple[float, float], resolution_m: float,
                 shape: tuple[int, int]) -> None:
        self.settings = settings
        self.origin_xy = (float(origin_xy[0]), float(origin_xy[1]))
        self.resolution_m = float(resolution_m)
        self.shape = (int(shape[0]), int(shape[1]))
        self._scratch = np.empty(0, dtype=np.float32)
        self._acc = np.zeros(self.shape, dtype=np.float32)

    def _buffer(self, size: int) -> np.ndarray:
        if self._scratch.size < size:
            self._scratch = np.empty(max(size, 2 * self._scratch.size), dtype=np.float32)
        return self._scratch[:size]

    def __call__(self, objects: Sequence[Any]) -> FloatArray:
        """``(ny, nx)`` float64 ``C_obj`` in ``[score_min, score_max]``.

        Args:
            objects: tracked objects (``position``, ``velocity``, ``score``), robot frame.

        Raises:
            InputError: a bad object, naming ``objects[i].<field>``.
        """
        settings, origin_xy, resolution_m, shape = self.settings, self.origin_xy, self.resolution_m, self.shape
        ny, nx = shape
        pos, vel, score = _object_arrays(objects, settings)
        nonzero = score != 0.0
        if not nonzero.any():
            return np.zeros(shape)
        pos, vel, score = pos[nonzero], vel[nonzero], score[nonzero]

        speed = np.hypot(vel[:, 0], vel[:, 1])
        moving = speed > 0.0
        safe = np.where(moving, speed, 1.0)
        ux = np.where(moving, vel[:, 0] / safe, 1.0)
        uy = np.where(moving, vel[:, 1] / safe, 0.0)
        sig_a, sig_b = gaussian_sigmas(speed, settings)
        centre = gaussian_centre(pos, vel, score, settings)
        cx, cy = centre[:, 0], centre[:, 1]

        # q = qa*dx^2 + 2*qb*dx*dy + qc*dy^2 with (dx, dy) from the centre, in float32
        inv_a2 = 1.0 / (sig_a * sig_a)
        inv_b2 = 1.0 / (sig_b * sig_b)
        qa = (ux * ux * inv_a2 + uy * uy * inv_b2).astype(np.float32)
        qc = (uy * uy * inv_a2 + ux * ux * inv_b2).astype(np.float32)
        qb = (ux * uy * (inv_a2 - inv_b2)).astype(np.float32)
        scale = (score / (1.0 - float(_TAIL32))).astype(np.float32)

        # Axis-aligned bounding box of the WINDOW_SIGMAS ellipse, as cell index ranges.
        hx = WINDOW_SIGMAS * np.hypot(sig_a * ux, sig_b * uy)
        hy = WINDOW_SIGMAS * np.hypot(sig_a * uy, sig_b * ux)
        ox, oy = origin_xy
        # clipped as floats before the integer cast, so far-away objects give empty windows
        j_lo = np.clip(np.ceil((cx - hx - ox) / resolution_m - 0.5), 0, nx).astype(np.int64)
        j_hi = np.clip(np.floor((cx + hx - ox) / resolution_m - 0.5), -1, nx - 1).astype(np.int64)
        i_lo = np.clip(np.ceil((cy - hy - oy) / resolution_m - 0.5), 0, ny).astype(np.int64)
        i_hi = np.clip(np.floor((cy + hy - oy) / resolution_m - 0.5), -1, ny - 1).astype(np.int64)
        wx = j_hi - j_lo + 1
        wy = i_hi - i_lo + 1
        visible = np.flatnonzero((wx > 0) & (wy > 0))
        if visible.size == 0:
            return np.zeros(shape)

        def area_of(k: int) -> int:
            return int(wx[k] * wy[k])

        acc = self._acc
        acc.fill(0.0)
        area = wx[visible] * wy[visible]
        order = visible[np.argsort(area, kind="stable")]
        start = 0
        while start < order.size:
            # a group's windows differ at most 2x in area, so padding wastes at most half
            stop = start + 1
            while stop < order.size and area_of(order[stop]) <= 2 * area_of(order[start]):
                stop += 1
            g = order[start:stop]
            start = stop
            jj = j_lo[g, None] + np.arange(int(wx[g].max()))
            ii = i_lo[g, None] + np.arange(int(wy[g].max()))
            dx = ((ox + (jj + 0.5) * resolution_m) - cx[g, None]).astype(np.float32)
            dy = ((oy + (ii + 0.5) * resolution_m) - cy[g, None]).astype(np.float32)
            ex = -0.5 * qa[g, None] * dx * dx
            ey = -0.5 * qc[g, None] * dy * dy
            by = -qb[g, None] * dy
            # -q/2 as a quadratic form, then truncated_gaussian(q) without the final division
            # (folded into scale); float32 is ~1e-7 relative, far below any cost resolution
            vals = self._buffer(g.size * dy.shape[1] * dx.shape[1]).reshape(g.size, dy.shape[1], dx.shape[1])
            np.multiply(by[:, :, None], dx[:, None, :], out=vals)
            vals += ex[:, None, :]
            vals += ey[:, :, None]
            np.exp(vals, out=vals)
            vals -= _TAIL32
            np.maximum(vals, 0.0, out=vals)
            for k, obj in enumerate(g):
                win = acc[i_lo[obj]:i_hi[obj] + 1, j_lo[obj]:j_hi[obj] + 1]
                win += scale[obj] * vals[k, :wy[obj], :wx[obj]]
        return clip_score(acc.astype(np.float64), settings)


def social_layer(objects: Sequence[Any], settings: CostmapSettings, origin_xy: tuple[float, float],
                 resolution_m: float, shape: tuple[int, int]) -> FloatArray:
    """One-off ``C_obj`` on the grid (see :class:`SocialLayer`); ``(ny, nx)`` float64.

    Raises:
        InputError: a bad object, naming ``objects[i].<field>``.
    """
    return SocialLayer(settings, origin_xy, resolution_m, shape)(objects)
