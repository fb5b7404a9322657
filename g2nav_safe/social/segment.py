"""Image segmenters: the camera image -> a per-pixel label image for the traversability mask.

The label set is :data:`LABEL_NAMES` (ids in that order). The simulator paints each class
with its :data:`GROUND_PALETTE` colour (people and objects shaded), so the embedded
:class:`PaletteSegmenter` reads the labels back from the rendered image; on a real robot a
learned segmenter sits behind the same :class:`Segmenter` protocol (:class:`SamSegmenter`).

Palette: every pair of colours is at least 90 apart (Euclidean RGB distance), so a
shading of +-20 per channel plus JPEG noise still lands nearest the right colour.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.errors import ConfigError, InputError, not_installed_note

__all__ = ["GROUND_KINDS", "GROUND_PALETTE", "LABEL_NAMES", "SEGMENTER_NAMES", "PaletteSegmenter", "SamSegmenter",
           "Segmenter", "available_segmenters", "check_image", "label_id", "make_segmenter"]

logger = logging.getLogger(__name__)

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

#: the names :func:`make_segmenter` knows, with the extra each needs ("" = none)
SEGMENTER_NAMES: dict[str, str] = {"palette": "", "sam": "models"}

#: bits kept per channel by the palette segmenter's colour look-up table (32^3 entries)
_LUT_BITS = 5


def label_id(name: str) -> int:
    """The id of label ``name`` in :data:`LABEL_NAMES` (-1 when it is not a known label)."""
    try:
        return LABEL_NAMES.index(name)
    except ValueError:
        return -1


def check_image(image: Any, field: str = "image") -> NDArray[np.uint8]:
    """``image`` as an ``(H, W, 3)`` uint8 array.

    Raises:
        InputError: not an ``(H, W, 3)`` uint8 array with ``H, W >= 1`` (``field`` is named).
    """
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(field, "an (H, W, 3) RGB image", f"shape {arr.shape}")
    if arr.dtype != np.uint8:
        raise InputError(field, "an (H, W, 3) uint8 RGB image", f"dtype {arr.dtype}")
    return arr


@runtime_checkable
class Segmenter(Protocol):
    """Anything that turns a camera image into a label image.

    Attributes:
        name: the segmenter's registry name (``"palette"``, ``"sam"``).
    """

    name: str

    def segment(self, image: NDArray[np.uint8]) -> tuple[NDArray[np.int16], tuple[str, ...]]:
        """Label every pixel of ``image``.

        Args:
            image: ``(H, W, 3)`` uint8 RGB.

        Returns:
            ``(labels, names)``: ``labels`` ``(H, W)`` int16, ``labels[v, u]`` indexes ``names``,
            -1 = unknown.

        Raises:
            InputError: ``image`` is not an ``(H, W, 3)`` uint8 array.
        """
        ...


class PaletteSegmenter:
    """The embedded segmenter: each pixel takes the label of the nearest palette colour.

    A pixel ``c`` gets label ``argmin_k |c - p_k|`` (Euclidean RGB distance to palette
    colour ``p_k``) if that distance is at most ``tolerance``, else -1 (unknown: drawn boxes,
    text, colours of no class). The decision is tabulated once on a quantised colour cube
    (``2^5`` levels per channel, each bin decided at its centre, so a pixel is judged within
    ``sqrt(3) * 4`` of its true colour): a 640 x 480 image costs a table look-up per pixel.

    Args:
        palette: label name -> RGB colour (default :data:`GROUND_PALETTE`); ids follow its order.
        tolerance: the largest colour distance still labelled (0..442).

    Raises:
        InputError: an empty palette, a colour that is not 3 integers in 0..255, or a bad tolerance.
    """

    name = "palette"

    def __init__(self, palette: dict[str, tuple[int, int, int]] | None = None, tolerance: float = 60.0) -> None:
        palette = GROUND_PALETTE if palette is None else palette
        if not isinstance(palette, dict) or not palette:
            raise InputError("palette", "a non-empty dict label name -> (r, g, b)", repr(palette)[:80])
        colours = np.array([tuple(c) for c in palette.values()], dtype=float)
        if colours.shape != (len(palette), 3) or not ((colours >= 0) & (colours <= 255)).all():
            raise InputError("palette", "colours of 3 values in 0..255", repr(palette)[:80])
        tol = float(tolerance)
        if not (math.isfinite(tol) and 0.0 <= tol <= 442.0):
            raise InputError("tolerance", "a colour distance in [0, 442]", repr(tolerance))
        self.names: tuple[str, ...] = tuple(palette)
        self.tolerance = tol
        step = 1 << (8 - _LUT_BITS)
        levels = np.arange(1 << _LUT_BITS) * step + (step - 1) / 2.0
        cube = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), axis=-1).reshape(-1, 3)
        d2 = ((cube[:, None, :] - colours[None, :, :]) ** 2).sum(axis=2)
        nearest = d2.argmin(axis=1)
        ok = d2[np.arange(len(cube)), nearest] <= tol * tol
        self._lut = np.where(ok, nearest, -1).astype(np.int16)

    def segment(self, image: NDArray[np.uint8]) -> tuple[NDArray[np.int16], tuple[str, ...]]:
        """Label every pixel by its nearest palette colour (see the class docstring)."""
        img = check_image(image)
        shift = 8 - _LUT_BITS
        q = img >> np.uint8(shift)
        index = (q[..., 0].astype(np.intp) << (2 * _LUT_BITS)) | (q[..., 1].astype(np.intp) << _LUT_BITS) \
            | q[..., 2].astype(np.intp)
        return self._lut[index], self.names


class SamSegmenter:
    """The ground the robot stands on, segmented by Segment Anything (SAM) through transformers.

    SAM is prompted with points at the bottom centre of the image (the ground just in front
    of the robot, for a forward-looking camera); of its candidate masks the one with the
    highest predicted IoU is kept, up-sampled to the input's size. That region is labelled
    ``floor`` (traversable ground) and every other pixel -1 (unknown): SAM knows shapes, not
    classes, so it can say where the robot's ground continues but not what the rest is.
    Alone it therefore marks no ground non-traversable (the traversability memory only
    penalises labels in ``social.non_traversable_labels``); it refines, for a model reply or
    a later classifier, which pixels belong to the ground the robot is on.

    Args:
        model_dir: a directory holding a ``SamModel`` and a ``SamProcessor`` (``save_pretrained``
            layout; local weights only, nothing is downloaded).
        device: torch device (``"cpu"``, ``"cuda"``).
        prompt_rows: heights of the prompt points as fractions of the image height (0 = top).
        prompt_cols: horizontal positions of the prompt points as fractions of the width.

    Raises:
        ConfigError: naming ``social.segmenter`` when transformers or torch is missing (extra
            ``models``), or ``social.sam_dir`` when the directory is missing or does not load.
    """

    name = "sam"

    def __init__(self, model_dir: str | Path, device: str = "cpu", prompt_rows: tuple[float, ...] = (0.92,),
                 prompt_cols: tuple[float, ...] = (0.4, 0.5, 0.6)) -> None:
        try:
            import torch
            from transformers import SamModel, SamProcessor
        except ImportError as exc:
            raise ConfigError("social.segmenter", "sam", "an installed segmenter"
                              + not_installed_note({"sam": "models"})) from exc
        path = Path(model_dir)
        if not str(model_dir) or not path.is_dir():
            raise ConfigError("social.sam_dir", str(model_dir), "a directory with a saved SamModel and SamProcessor")
        for field, values in (("prompt_rows", prompt_rows), ("prompt_cols", prompt_cols)):
            if not values or not all(isinstance(f, (int, float)) and 0.0 <= f <= 1.0 for f in values):
                raise InputError(field, "fractions in [0, 1] of the image size", repr(values))
        try:
            self._processor = SamProcessor.from_pretrained(str(path), local_files_only=True)
            self._model = SamModel.from_pretrained(str(path), local_files_only=True).to(device).eval()
        except (OSError, ValueError, KeyError) as exc:
            raise ConfigError("social.sam_dir", str(model_dir),
                              f"a directory with a saved SamModel and SamProcessor ({exc})") from exc
        self._torch = torch
        self.device = device
        self._rows = tuple(float(r) for r in prompt_rows)
        self._cols = tuple(float(c) for c in prompt_cols)
        self.names: tuple[str, ...] = LABEL_NAMES
        self._floor = np.int16(label_id("floor"))
        logger.info("SAM segmenter loaded from %s on %s", path, device)

    def prompt_points(self, height_px: int, width_px: int) -> list[list[float]]:
        """The prompt points ``[[u, v], ...]`` [px] of an image of this size (bottom centre)."""
        return [[c * (width_px - 1), r * (height_px - 1)] for r in self._rows for c in self._cols]

    def segment(self, image: NDArray[np.uint8]) -> tuple[NDArray[np.int16], tuple[str, ...]]:
        """The bottom-centre ground region as ``floor``, the rest -1 (see the class docstring)."""
        img = check_image(image)
        h, w = img.shape[:2]
        inputs = self._processor(images=img, input_points=[[self.prompt_points(h, w)]], return_tensors="pt")
        inputs = {k: v.to(self.device) if hasattr(v, "to") else v for k, v in inputs.items()}
        with self._torch.no_grad():
            out = self._model(**inputs, multimask_output=True)
        masks = self._processor.image_processor.post_process_masks(
            out.pred_masks.cpu(), inputs["original_sizes"].cpu(), inputs["reshaped_input_sizes"].cpu())
        candidates = masks[0][0].numpy()  # (n_masks, H, W) bool of the one prompt
        best = int(out.iou_scores[0, 0].cpu().argmax())
        ground = candidates[best]
        if ground.shape != (h, w):
            raise InputError("sam.pred_masks", f"a mask of the input's size {(h, w)}", f"shape {ground.shape}")
        labels = np.full((h, w), -1, dtype=np.int16)
        labels[ground] = self._floor
        return labels, self.names


def available_segmenters() -> list[str]:
    """The segmenter names usable on this installation (``sam`` needs torch and transformers)."""
    import importlib.util

    def installed(extra: str) -> bool:
        return not extra or all(importlib.util.find_spec(m) is not None for m in ("torch", "transformers"))
    return [name for name, extra in SEGMENTER_NAMES.items() if installed(extra)]


def make_segmenter(name: str, settings: Any = None) -> Segmenter:
    """The segmenter called ``name``.

    Args:
        name: ``"palette"`` (embedded, no dependency) or ``"sam"`` (extra ``models``; weights
            from ``social.sam_dir``).
        settings: a :class:`~g2nav_safe.config.StackSettings` or its ``social`` section
            (only ``sam`` reads it); ``None`` = the defaults.

    Raises:
        ConfigError: naming ``social.segmenter`` for an unknown name (the known ones are
            listed) or a missing extra, ``social.sam_dir`` for ``sam`` without a weights directory.
    """
    if name not in SEGMENTER_NAMES:
        available = available_segmenters()
        missing = {n: extra for n, extra in SEGMENTER_NAMES.items() if n not in available}
        raise ConfigError("social.segmenter", name, "one of " + ", ".join(available) + not_installed_note(missing))
    if name == "palette":
        return PaletteSegmenter()
    social = getattr(settings, "social", settings)
    sam_dir = getattr(social, "sam_dir", "") if social is not None else ""
    if not sam_dir:
        raise ConfigError("social.sam_dir", sam_dir, "a directory of SAM weights when social.segmenter is 'sam'")
    return SamSegmenter(sam_dir)
