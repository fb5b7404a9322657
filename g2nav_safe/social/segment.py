"""Image segmenters: the camera image -> a per-pixel label image for the traversability mask.

The label set is :data:`LABEL_NAMES` (ids in that order). The simulator paints each class
with its :data:`GROUND_PALETTE` colour (people and objects shaded), so the embedded
:class:`PaletteSegmenter` reads the labels back from the rendered image; on a real robot a
learned segmenter sits behind the same :class:`Segmenter` protocol (:class:`SamSegmenter`).

Palette: every pair of colours is at least 90 apart (Euclidean RGB distance), so a
shading of +-20 per channel plus JPEG noise still lands nearest the right colour.
"""

from __future__ import annotations

__all__ = ["GROUND_KINDS", "GROUND_PALETTE", "LABEL_NAMES", "label_id"]

#: colour (RGB) of each label class the simulator renders and the palette segmenter reads;
#: ground kinds first (sim/world.py's region kinds plus sidewalk), then non-ground classes
GROUND_PALETTE: dict[str, tuple[int, int, int]] = {
    "floor": (200, 200, 180),
    "path": (170, 120, 60),
    "grass": (60, 170, 60),
    "car-park": (110, 110, 150),
    "road": (45, 45, 50),
    "sidewalk": (240, 120, 210),
    "wall": (250, 240, 90),
    "person": (220, 40, 40),
    "object": (40, 60, 230),
    "sky": (130, 210, 255),
}

#: label names in id order (label id ``i`` is ``LABEL_NAMES[i]``; -1 = unknown)
LABEL_NAMES: tuple[str, ...] = tuple(GROUND_PALETTE)

#: the labels that are ground the robot could stand on (traversable or not)
GROUND_KINDS: tuple[str, ...] = ("floor", "path", "grass", "car-park", "road", "sidewalk")


def label_id(name: str) -> int:
    """The id of label ``name`` in :data:`LABEL_NAMES` (-1 when it is not a known label)."""
    try:
        return LABEL_NAMES.index(name)
    except ValueError:
        return -1
