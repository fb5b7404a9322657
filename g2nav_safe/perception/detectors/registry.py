"""The detector registry: which detectors exist, and building one by name.

This module owns the detector names (like the planners' registry, :mod:`planners`).
:func:`make_detector` builds the one registered under a name as ``Cls(settings, camera=camera)``;
an unknown name raises :class:`DetectorNotFound` (a :class:`~g2nav_safe.errors.ConfigError`
listing the available names and naming the extra of each known one that is not installed); a
known one whose optional dependency is missing raises
:class:`~g2nav_safe.errors.MissingDependency` naming the pip extra.

========================  =====================================================  ==============
name                      class                                                  extra (module)
========================  =====================================================  ==============
``sim``                   :class:`~g2nav_safe.perception.detectors.sim.SimDetector`  core
``lidar``                 :class:`~g2nav_safe.perception.detectors.lidar.LidarDetector`  core (scipy)
``hog``                   ``g2nav_safe.perception.detectors.hog.HogDetector``     perception (cv2)
``grounding-dino``        ``g2nav_safe.perception.detectors.hf.GroundingDinoDetector``  models (transformers)
``owlv2``                 ``g2nav_safe.perception.detectors.hf.Owlv2Detector``   models (transformers)
========================  =====================================================  ==============
"""

from __future__ import annotations

from typing import Any

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import LazyClass, not_installed_note
from g2nav_safe.perception.detectors.base import Detector
from g2nav_safe.perception.registry import PerceptionNotFound

__all__ = ["DetectorNotFound", "available_detectors", "check_detector_name", "known_detectors",
           "make_detector"]

_PKG = "g2nav_safe.perception.detectors"

_REGISTRY: dict[str, LazyClass] = {
    "sim": LazyClass(f"{_PKG}.sim", "SimDetector", "core", "numpy"),
    "lidar": LazyClass(f"{_PKG}.lidar", "LidarDetector", "core", "scipy"),
    "hog": LazyClass(f"{_PKG}.hog", "HogDetector", "perception", "cv2"),
    "grounding-dino": LazyClass(f"{_PKG}.hf", "GroundingDinoDetector", "models", "transformers"),
    "owlv2": LazyClass(f"{_PKG}.hf", "Owlv2Detector", "models", "transformers"),
}


class DetectorNotFound(PerceptionNotFound):
    """An unknown detector name was requested.

    A :class:`~g2nav_safe.perception.registry.PerceptionNotFound` (so a
    :class:`~g2nav_safe.errors.ConfigError`): ``field`` names where the name came from
    (``perception.detector`` by default, ``--detector`` from the command line), ``value`` is the
    name; ``name``, ``available`` and ``unavailable`` (name -> the pip extra to install) as there.
    Message: ``"<field>: unknown detector 'x'; available: sim, lidar[; not installed: ...]"``.
    """

    def __init__(self, name: str, available: list[str], unavailable: dict[str, str] | None = None,
                 field: str = "perception.detector") -> None:
        super().__init__(name, available, unavailable, field)
        self.expected = "one of the detectors " + ", ".join(known_detectors())
        msg = f"{field}: unknown detector {name!r}; available: {', '.join(available) or 'none'}"
        self.args = (msg + not_installed_note(self.unavailable),)


def known_detectors() -> list[str]:
    """Every registered detector name, installed or not."""
    return list(_REGISTRY)


def available_detectors() -> list[str]:
    """Names of the detectors whose dependencies import on this installation."""
    return [n for n, b in _REGISTRY.items() if b.installed()]


def _not_found(name: Any, field: str) -> DetectorNotFound:
    avail = available_detectors()
    missing = {n: b.extra for n, b in _REGISTRY.items() if n not in avail}
    return DetectorNotFound(name, avail, missing, field)


def check_detector_name(name: Any, field: str = "perception.detector") -> None:
    """Refuse a name that is not registered (a registered one whose extra is missing passes).

    Raises:
        DetectorNotFound: naming ``field`` and listing the available names.
    """
    if not isinstance(name, str) or name not in _REGISTRY:
        raise _not_found(name, field)


def make_detector(name: str, settings: StackSettings | None = None, *, camera: Any = None,
                  field: str = "perception.detector") -> Detector:
    """Construct the detector registered as ``name``.

    Args:
        name: a name of :func:`available_detectors`.
        settings: the stack's settings (``None``: the defaults).
        camera: the camera model (:class:`~g2nav_safe.perception.camera_model.CameraModel`), for
            the detectors that check boxes against the image size or project points into it.
        field: where ``name`` came from, for the error message.

    Raises:
        DetectorNotFound: unknown name (the message lists what is available).
        MissingDependency: known name whose optional dependency is missing (the extra is named).
    """
    check_detector_name(name, field)
    cls = _REGISTRY[name].load(f"detector {name!r}")
    detector: Detector = cls(StackSettings() if settings is None else settings, camera=camera)
    return detector
