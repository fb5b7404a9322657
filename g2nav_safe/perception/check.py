"""Registration check on labelled real frames: how far registered boxes land from the labelled 3D centres.

:func:`registration_check` takes :class:`~g2nav_safe.perception.datasets.Sample` frames
(KITTI, nuScenes) and measures three things:

* **registration**: every labelled 2D box in scope (KITTI: Pedestrian, Cyclist, Car with
  ``occluded`` 0, and separately ``occluded`` 1; nuScenes: pedestrians with at least
  :data:`NUSCENES_MIN_POINTS` LiDAR points in the camera's view) is registered in the
  cloud by :class:`~g2nav_safe.perception.registration.Registrar`, as a detector's box
  would be; the error is the ground-plane (xy) distance between the registered position
  and the labelled 3D centre. Per label: ``n``, ``median_error_m``, ``p90_error_m``,
  ``n_fallback`` (pinhole range, no cluster), ``n_missing`` (no observation at all).
* **lidar**: the ``lidar`` detector's clusters against the labels. A detection matches a
  label of a compatible class (:data:`COMPATIBLE`) within :data:`MATCH_RADIUS_M` in the
  ground plane (one-to-one, nearest first). Labels count when within the detector's
  range (KITTI also: their centre in the camera image, the only region KITTI labels);
  detections count for precision in the same region. Precision on KITTI is a lower
  bound: KITTI leaves objects unlabelled (``DontCare``, anything off the road).
* **hog**: the ``hog`` detector's recall on the labelled KITTI pedestrian boxes (2D IoU >= 0.5;
  skipped, with a note, when the detector is not available). Not run on nuScenes.

A user checks a calibration this way: a wrong extrinsic moves every registered box, and
the errors grow far beyond the bars the shipped data meets.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import G2NavError
from g2nav_safe.perception.datasets import LabelledObject, Sample
from g2nav_safe.perception.types import Detection

logger = logging.getLogger(__name__)

__all__ = ["COMPATIBLE", "MATCH_RADIUS_M", "NUSCENES_MIN_POINTS", "CheckReport", "DetectorStats", "LabelStats",
           "format_report", "registration_check"]

#: a detection matches a label within this ground-plane distance [m]
MATCH_RADIUS_M = 1.0
#: nuScenes pedestrians with fewer LiDAR points in their box are not registered
NUSCENES_MIN_POINTS = 5
#: a labelled object's detector label -> the ``lidar`` detector labels that may match it
COMPATIBLE: Mapping[str, frozenset[str]] = {
    "person": frozenset({"person"}),
    "cyclist": frozenset({"person", "car"}),  # a rider and bicycle: tall and narrow, or long
    "car": frozenset({"car"}),
}
#: KITTI classes registered, and the occlusion states reported
_KITTI_REGISTERED = ("Pedestrian", "Cyclist", "Car")
#: a 2D detection matches a labelled box at this IoU
_HOG_IOU = 0.5


@dataclass(frozen=True)
class LabelStats:
    """Registration errors of one label.

    Attributes:
        label: the dataset's class (``"Pedestrian"``, ``"pedestrian"``, ...).
        n: registered boxes (with an observation).
        median_error_m, p90_error_m: ground-plane error [m] (``nan`` when ``n`` is 0).
        max_error_m: the largest error [m].
        n_fallback: boxes registered by the pinhole fallback (too few points in the crop).
        n_missing: boxes that gave no observation.
        errors_m: every error [m], in frame order.
    """

    label: str
    n: int
    median_error_m: float
    p90_error_m: float
    max_error_m: float
    n_fallback: int
    n_missing: int
    errors_m: tuple[float, ...] = ()

    @classmethod
    def of(cls, label: str, errors: list[float], n_fallback: int, n_missing: int) -> LabelStats:
        e = np.asarray(errors, dtype=float)
        if len(e) == 0:
            return cls(label, 0, math.nan, math.nan, math.nan, n_fallback, n_missing)
        return cls(label, len(e), float(np.median(e)), float(np.percentile(e, 90.0)), float(e.max()),
                   n_fallback, n_missing, tuple(float(v) for v in e))

    def to_json(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["errors_m"] = list(self.errors_m)
        return out


@dataclass(frozen=True)
class DetectorStats:
    """A detector against the labels of one class.

    Attributes:
        label: the dataset's class (``"Pedestrian"``, ...) or the detector's label (precision rows).
        n_labels: labelled objects in the evaluated region.
        n_matched: labels matched by a detection.
        n_detections: detections in the region (of a compatible label).
        n_true: detections that matched a label.
        recall: ``n_matched / n_labels`` (``nan`` without labels).
        precision: ``n_true / n_detections`` (``nan`` without detections).
    """

    label: str
    n_labels: int
    n_matched: int
    n_detections: int
    n_true: int

    @property
    def recall(self) -> float:
        return self.n_matched / self.n_labels if self.n_labels else math.nan

    @property
    def precision(self) -> float:
        return self.n_true / self.n_detections if self.n_detections else math.nan

    def to_json(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "recall": self.recall, "precision": self.precision}


@dataclass(frozen=True)
class CheckReport:
    """What :func:`registration_check` measured.

    Attributes:
        dataset: ``"kitti"`` or ``"nuscenes"``.
        n_frames: frames checked.
        registration: label -> errors of the boxes in scope (KITTI unoccluded; nuScenes >= 5 points).
        registration_occluded_1: KITTI partly occluded boxes (``occluded`` 1); empty for nuScenes.
        lidar: label -> the ``lidar`` detector's recall (and precision of compatible detections).
        lidar_precision: detector label -> precision of its detections in the labelled region.
        hog: the ``hog`` detector on the pedestrian boxes, ``None`` if it was not run.
        notes: why a part was not run, and other remarks.
    """

    dataset: str
    n_frames: int
    registration: dict[str, LabelStats]
    registration_occluded_1: dict[str, LabelStats] = field(default_factory=dict)
    lidar: dict[str, DetectorStats] = field(default_factory=dict)
    lidar_precision: dict[str, DetectorStats] = field(default_factory=dict)
    hog: DetectorStats | None = None
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """Plain-dict form; ``registration`` holds ``median_error_m`` and ``p90_error_m`` per label."""
        return {
            "dataset": self.dataset, "n_frames": self.n_frames,
            "registration": {k: v.to_json() for k, v in self.registration.items()},
            "registration_occluded_1": {k: v.to_json() for k, v in self.registration_occluded_1.items()},
            "lidar": {k: v.to_json() for k, v in self.lidar.items()},
            "lidar_precision": {k: v.to_json() for k, v in self.lidar_precision.items()},
            "hog": None if self.hog is None else self.hog.to_json(),
            "notes": list(self.notes),
        }


def _in_scope(dataset: str, obj: LabelledObject) -> str | None:
    """Which registration table the object belongs to: ``"main"``, ``"occluded_1"``, or ``None``."""
    if obj.box_xyxy is None:
        return None
    if dataset == "kitti":
        if obj.kind not in _KITTI_REGISTERED:
            return None
        return {0: "main", 1: "occluded_1"}.get(obj.occluded)
    if obj.kind == "pedestrian" and obj.num_points >= NUSCENES_MIN_POINTS:
        return "main"
    return None


def _with_ground(settings: StackSettings, ground_z_m: float) -> StackSettings:
    p = settings.perception
    return dataclasses.replace(settings, perception=dataclasses.replace(
        p, registration=dataclasses.replace(p.registration, ground_z_m=ground_z_m),
        lidar=dataclasses.replace(p.lidar, ground_z_m=ground_z_m)))


def _match(det_xy: np.ndarray, label_xy: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one nearest-first matching within :data:`MATCH_RADIUS_M`.

    Args:
        det_xy: ``(D, 2)`` detection positions [m].
        label_xy: ``(L, 2)`` label positions [m].
        allowed: ``(D, L)`` bool, the pair's classes are compatible.

    Returns:
        ``(D,)`` matched label index per detection (-1 none), ``(L,)`` matched detection per label.
    """
    det_of_label = np.full(len(label_xy), -1)
    label_of_det = np.full(len(det_xy), -1)
    if len(det_xy) == 0 or len(label_xy) == 0:
        return label_of_det, det_of_label
    dist = np.linalg.norm(det_xy[:, None, :] - label_xy[None, :, :], axis=2)
    dist[~allowed] = np.inf
    for flat in np.argsort(dist, axis=None):
        i, j = np.unravel_index(flat, dist.shape)
        if dist[i, j] > MATCH_RADIUS_M:
            break
        if label_of_det[i] < 0 and det_of_label[j] < 0:
            label_of_det[i], det_of_label[j] = j, i
    return label_of_det, det_of_label


def _iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


class _Tally:
    """Counts of one part of the check, accumulated over frames."""

    def __init__(self) -> None:
        self.errors: dict[str, dict[str, list[float]]] = {"main": {}, "occluded_1": {}}
        self.fallback: dict[str, dict[str, int]] = {"main": {}, "occluded_1": {}}
        self.missing: dict[str, dict[str, int]] = {"main": {}, "occluded_1": {}}
        self.recall: dict[str, list[int]] = {}  # label -> [n_labels, n_matched]
        self.precision: dict[str, list[int]] = {}  # detector label -> [n_detections, n_true]
        self.hog = [0, 0, 0, 0]  # labels, matched, detections, true

    def ensure(self, table: str, kind: str) -> None:
        """Make ``kind`` a row of ``table`` (a label in scope is reported even when no frame has one)."""
        self.errors[table].setdefault(kind, [])
        self.fallback[table].setdefault(kind, 0)
        self.missing[table].setdefault(kind, 0)

    def add_registration(self, table: str, kind: str, error: float | None, fallback: bool) -> None:
        self.ensure(table, kind)
        if error is None:
            self.missing[table][kind] += 1
            return
        self.errors[table][kind].append(error)
        self.fallback[table][kind] += int(fallback)

    def stats(self, table: str) -> dict[str, LabelStats]:
        return {k: LabelStats.of(k, v, self.fallback[table][k], self.missing[table][k])
                for k, v in sorted(self.errors[table].items())}


def _register(sample: Sample, settings: StackSettings, tally: _Tally) -> None:
    from g2nav_safe.perception.registration import Registrar

    scoped = [(o, t) for o in sample.objects if (t := _in_scope(sample.dataset, o)) is not None]
    if not scoped:
        return
    registrar = Registrar(sample.camera, settings.perception.registration)
    detections = [Detection(o.box_xyxy, o.label) for o, _ in scoped]  # type: ignore[arg-type]
    for (obj, table), reg in zip(scoped, registrar.register(sample.points_xyz, detections), strict=True):
        obs = reg.observation
        error = None if obs is None else float(np.linalg.norm(obs.position - obj.centre_xyz[:2]))
        tally.add_registration(table, obj.kind, error, bool(reg.fallback))
        if error is not None and error > 1.0:
            logger.info("%s: %s at %.1f m registered %.2f m off", sample.name, obj.kind,
                        float(np.hypot(*obj.centre_xyz[:2])), error)


def _lidar_region(sample: Sample, xyz: np.ndarray, max_range_m: float) -> np.ndarray:
    """Which positions the labels cover: within range, and (KITTI) centre in the camera image."""
    inside = np.hypot(xyz[:, 0], xyz[:, 1]) <= max_range_m
    if sample.dataset == "kitti" and len(xyz):
        uv, depth = sample.camera.project(xyz)
        inside &= sample.camera.in_image(uv, depth)
    return inside


def _lidar(sample: Sample, detector: Any, settings: StackSettings, tally: _Tally) -> None:
    rng = settings.perception.lidar.max_range_m
    labelled = [o for o in sample.objects if o.label in COMPATIBLE]
    lab_xyz = np.array([o.centre_xyz for o in labelled]).reshape(-1, 3)
    lab_in = _lidar_region(sample, lab_xyz, rng)
    observations = detector.detect_points(sample.points_xyz, sample.stamp_s)
    det_xy = np.array([o.position for o in observations]).reshape(-1, 2)
    # a detection's height is not reported in the ground plane: place it at the ground + 1 m for the image test
    det_xyz = np.column_stack([det_xy, np.full(len(det_xy), sample.ground_z_m + 1.0)])
    det_in = _lidar_region(sample, det_xyz, rng)
    allowed = np.array([[o.label in COMPATIBLE[lab.label] for lab in labelled] for o in observations],
                       dtype=bool).reshape(len(observations), len(labelled))
    allowed &= det_in[:, None] & lab_in[None, :]
    label_of_det, det_of_label = _match(det_xy, lab_xyz[:, :2], allowed)
    for j, lab in enumerate(labelled):
        if lab_in[j]:
            counts = tally.recall.setdefault(lab.kind, [0, 0])
            counts[0] += 1
            counts[1] += int(det_of_label[j] >= 0)
    scored = frozenset().union(*COMPATIBLE.values())
    for i, obs in enumerate(observations):
        if det_in[i] and obs.label in scored:  # no label class says whether a bag or a pole is right
            counts = tally.precision.setdefault(obs.label, [0, 0])
            counts[0] += 1
            counts[1] += int(label_of_det[i] >= 0)


def _hog(sample: Sample, detector: Any, tally: _Tally) -> None:
    people = [o.box_xyxy for o in sample.objects
              if o.box_xyxy is not None and o.kind in ("Pedestrian", "pedestrian")
              and (sample.dataset != "nuscenes" or o.num_points >= NUSCENES_MIN_POINTS)]
    boxes = [d.box_xyxy for d in detector.detect(sample.image(), sample.stamp_s)]
    used: set[int] = set()
    matched = 0
    for box in people:
        scores = [(_iou(box, b), k) for k, b in enumerate(boxes) if k not in used]
        best = max(scores, default=(0.0, -1))
        if best[0] >= _HOG_IOU:
            used.add(best[1])
            matched += 1
    tally.hog[0] += len(people)
    tally.hog[1] += matched
    tally.hog[2] += len(boxes)
    tally.hog[3] += len(used)


def _detector(name: str, settings: StackSettings, camera: Any, notes: list[str]) -> Any:
    """The named detector, or ``None`` (with a note saying why) when it cannot be built."""
    try:
        from g2nav_safe.perception.detectors import make_detector

        return make_detector(name, settings, camera=camera)
    except (ImportError, G2NavError) as exc:
        notes.append(f"{name} detector not run: {exc}")
        return None


def registration_check(samples: Iterable[Sample], settings: StackSettings | None = None, *,
                       lidar: bool = True, hog: bool = True, progress: bool = False,
                       total: int | None = None) -> CheckReport:
    """Register the labelled boxes of ``samples`` and run the detectors against the labels.

    Args:
        samples: labelled frames of one dataset (:func:`~g2nav_safe.perception.datasets.load_kitti`,
            :func:`~g2nav_safe.perception.datasets.load_nuscenes`).
        settings: the stack's settings (registration, lidar detector); each frame's ground
            height replaces ``registration.ground_z_m`` and ``lidar.ground_z_m``.
        lidar: also run the ``lidar`` detector.
        hog: also run the ``hog`` detector (KITTI pedestrians; skipped with a note if missing).
        progress: show a progress bar (tqdm) when there is more than one frame.
        total: the number of frames, for the bar.

    Returns:
        The :class:`CheckReport`.

    Raises:
        InputError: a frame's files do not parse (raised by the loaders while iterating).
    """
    base = StackSettings() if settings is None else settings
    tally = _Tally()
    notes: list[str] = []
    lidar_det: Any = None
    hog_det: Any = None
    dataset = ""
    n_frames = 0
    iterator: Iterable[Sample] = samples
    if progress and (total is None or total > 1):
        from tqdm import tqdm

        iterator = tqdm(samples, total=total, unit="frame", desc="perception-check")
    for sample in iterator:
        n_frames += 1
        dataset = dataset or sample.dataset
        frame_settings = _with_ground(base, sample.ground_z_m)
        _register(sample, frame_settings, tally)
        if lidar and lidar_det is not False:
            # built per frame: the frame's ground height is a setting of the detector
            lidar_det = _detector("lidar", frame_settings, None, notes) or False
            if lidar_det:
                _lidar(sample, lidar_det, frame_settings, tally)
        if hog and sample.dataset == "kitti":
            if hog_det is None:
                hog_det = _detector("hog", frame_settings, sample.camera, notes) or False
            if hog_det:
                _hog(sample, hog_det, tally)
    for kind in _KITTI_REGISTERED if dataset == "kitti" else ("pedestrian",) if dataset == "nuscenes" else ():
        tally.ensure("main", kind)
    hog_stats = None
    if hog_det:
        hog_stats = DetectorStats("Pedestrian", *tally.hog)
    return CheckReport(
        dataset=dataset, n_frames=n_frames, registration=tally.stats("main"),
        registration_occluded_1=tally.stats("occluded_1") if dataset == "kitti" else {},
        lidar={k: DetectorStats(k, n, m, 0, 0) for k, (n, m) in sorted(tally.recall.items())},
        lidar_precision={k: DetectorStats(k, 0, 0, n, t) for k, (n, t) in sorted(tally.precision.items())},
        hog=hog_stats, notes=tuple(notes))


def _fmt(value: float, digits: int = 2) -> str:
    return "-" if not math.isfinite(value) else f"{value:.{digits}f}"


def format_report(report: CheckReport) -> str:
    """The report as text tables (registration per label, the lidar detector, HOG)."""
    lines = [f"perception-check: {report.dataset}, {report.n_frames} frame{'s' if report.n_frames != 1 else ''}",
             "", "registration of the labelled 2D boxes (ground-plane error to the labelled 3D centre)"]
    head = f"  {'label':<24}{'n':>4}{'median [m]':>12}{'p90 [m]':>10}{'max [m]':>10}{'fallback':>10}{'missing':>9}"
    lines.append(head)
    tables = [("", report.registration), (" (occluded 1)", report.registration_occluded_1)]
    for suffix, table in tables:
        for label, s in table.items():
            lines.append(f"  {label + suffix:<24}{s.n:>4}{_fmt(s.median_error_m):>12}{_fmt(s.p90_error_m):>10}"
                         f"{_fmt(s.max_error_m):>10}{s.n_fallback:>10}{s.n_missing:>9}")
    if not report.registration:
        lines.append("  (no labelled box in scope)")
    if report.lidar or report.lidar_precision:
        lines += ["", f"lidar detector (a match: compatible class within {MATCH_RADIUS_M:g} m)",
                  f"  {'label':<24}{'labels':>8}{'matched':>9}{'recall':>8}"]
        lines += [f"  {k:<24}{s.n_labels:>8}{s.n_matched:>9}{_fmt(s.recall):>8}" for k, s in report.lidar.items()]
        lines.append(f"  {'detections':<24}{'n':>8}{'true':>9}{'precision':>10}")
        lines += [f"  {k:<24}{s.n_detections:>8}{s.n_true:>9}{_fmt(s.precision):>10}"
                  for k, s in report.lidar_precision.items()]
    if report.hog is not None:
        h = report.hog
        lines += ["", (f"hog detector on the labelled pedestrians (IoU >= {_HOG_IOU:g}): recall {_fmt(h.recall)} "
                       f"({h.n_matched}/{h.n_labels}), {h.n_detections} detections, precision {_fmt(h.precision)}")]
    lines += [f"note: {n}" for n in report.notes]
    return "\n".join(lines)
