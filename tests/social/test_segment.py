"""The label palette, the palette segmenter and the segmenter registry."""

from __future__ import annotations

import itertools
import math
import time

import cv2
import numpy as np
import pytest

from g2nav_safe.config import SocialSettings, StackSettings, from_mapping
from g2nav_safe.errors import ConfigError, InputError
from g2nav_safe.social.segment import (
    GROUND_KINDS,
    GROUND_PALETTE,
    LABEL_NAMES,
    PaletteSegmenter,
    Segmenter,
    label_id,
    make_segmenter,
)


def test_palette_colours_are_far_apart_and_cover_the_simulators_ground_kinds() -> None:
    from g2nav_safe.sim.world import REGION_TRAVERSABLE

    colours = {k: np.array(v, float) for k, v in GROUND_PALETTE.items()}
    closest = min(float(np.linalg.norm(colours[a] - colours[b])) for a, b in itertools.combinations(colours, 2))
    assert closest >= 90.0
    assert set(REGION_TRAVERSABLE) <= set(GROUND_KINDS) <= set(LABEL_NAMES)
    assert {"sidewalk", "wall", "person", "object", "sky"} <= set(LABEL_NAMES)
    assert LABEL_NAMES == tuple(GROUND_PALETTE) and [label_id(n) for n in LABEL_NAMES] == list(range(len(LABEL_NAMES)))
    assert label_id("lava") == -1
    settings = SocialSettings()
    assert set(settings.traversable_labels) | set(settings.non_traversable_labels) <= set(GROUND_KINDS)


def _rendered_scene(width: int = 640, height: int = 480, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A rendered camera picture and its true labels: sky, a wall, floor / road / grass / path /
    sidewalk / car-park bands, people and bags; every region shaded by +-20 (a smooth gradient and
    per-shape offsets), then JPEG-encoded at quality 85 and decoded (cv2)."""
    rng = np.random.default_rng(seed)
    ids = {n: label_id(n) for n in LABEL_NAMES}
    labels = np.full((height, width), ids["sky"], np.int16)
    horizon = height // 3
    labels[horizon // 2:horizon, : width // 3] = ids["wall"]
    bands = ["road", "car-park", "grass", "sidewalk", "path", "floor"]
    edges = np.linspace(horizon, height, len(bands) + 1).astype(int)
    for name, a, b in zip(bands, edges[:-1], edges[1:]):
        labels[a:b] = ids[name]
    labels[edges[2]:edges[4], : width // 4] = ids["grass"]  # a lawn on the left
    shade = np.zeros((height, width))
    for k in range(6):  # people (tall) and bags (small), each with its own shade
        x0, y0 = int(rng.integers(0, width - 60)), int(rng.integers(horizon, height - 120))
        cv2.rectangle(labels, (x0, y0), (x0 + 40, y0 + 110), ids["person"], -1)
        cv2.rectangle(shade, (x0, y0), (x0 + 40, y0 + 110), float(rng.uniform(-20, 20)), -1)
        bx, by = x0 + 45, y0 + 80
        cv2.ellipse(labels, (bx, by), (12, 9), 0, 0, 360, ids["object"], -1)
        cv2.ellipse(shade, (bx, by), (12, 9), 0, 0, 360, float(rng.uniform(-20, 20)), -1)
    palette = np.array([GROUND_PALETTE[n] for n in LABEL_NAMES], float)
    gradient = np.linspace(-20.0, 20.0, width)[None, :, None] * np.linspace(1.0, -1.0, height)[:, None, None]
    image = palette[labels] + gradient + np.clip(shade, -20, 20)[..., None] + rng.normal(0.0, 2.0, (height, width, 3))
    image = np.clip(image, 0, 255).astype(np.uint8)
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
    assert ok
    return cv2.cvtColor(cv2.imdecode(jpeg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB), labels


def test_palette_segmenter_recovers_a_shaded_jpeg_rendering_at_over_95_percent() -> None:
    image, truth = _rendered_scene()
    seg = PaletteSegmenter()
    assert isinstance(seg, Segmenter) and seg.name == "palette"
    labels, names = seg.segment(image)
    assert labels.shape == truth.shape and labels.dtype == np.int16 and names == LABEL_NAMES
    accuracy = float((labels == truth).mean())
    assert accuracy > 0.95, accuracy
    for name in ("road", "grass", "floor", "person", "sky"):  # every class, not just the big ones
        k = label_id(name)
        assert (labels[truth == k] == k).mean() > 0.95, name
    # the bags are 24 x 18 px: JPEG's half-resolution chroma smears a blue rim of them into "unknown"
    bag = label_id("object")
    assert (labels[truth == bag] == bag).mean() > 0.8
    wrong_class = (labels != truth) & (labels >= 0)
    assert wrong_class.mean() < 0.01  # a pixel not recovered is mostly "unknown", rarely another class


def test_colours_of_no_class_are_unknown() -> None:
    image = np.zeros((4, 6, 3), np.uint8)
    image[:2] = (255, 0, 255)  # magenta: far from every palette colour
    image[2:] = GROUND_PALETTE["road"]
    labels, _ = PaletteSegmenter().segment(image)
    assert (labels[:2] == -1).all() and (labels[2:] == label_id("road")).all()
    tight, _ = PaletteSegmenter(tolerance=5.0).segment(np.clip(image.astype(int) + 30, 0, 255).astype(np.uint8))
    assert (tight == -1).all()


def test_a_custom_palette_gives_its_own_ids() -> None:
    seg = PaletteSegmenter({"tarmac": (0, 0, 0), "lawn": (0, 200, 0)})
    labels, names = seg.segment(np.array([[[5, 5, 5], [10, 190, 12]]], np.uint8))
    assert names == ("tarmac", "lawn") and labels.tolist() == [[0, 1]]


@pytest.mark.parametrize("image", [np.zeros((4, 4), np.uint8), np.zeros((4, 4, 4), np.uint8),
                                   np.zeros((4, 4, 3), np.float32), np.zeros((0, 4, 3), np.uint8)])
def test_a_bad_image_is_rejected_naming_image(image: np.ndarray) -> None:
    with pytest.raises(InputError) as err:
        PaletteSegmenter().segment(image)
    assert err.value.field == "image"


def test_bad_palettes_and_tolerances_are_rejected() -> None:
    with pytest.raises(InputError) as err:
        PaletteSegmenter({})
    assert err.value.field == "palette"
    with pytest.raises(InputError):
        PaletteSegmenter({"x": (0, 0, 300)})
    with pytest.raises(InputError) as err:
        PaletteSegmenter(tolerance=math.nan)
    assert err.value.field == "tolerance"


def test_palette_segmenter_labels_a_640x480_image_in_a_few_ms() -> None:
    image, _ = _rendered_scene()
    seg = PaletteSegmenter()
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        seg.segment(image)
        best = min(best, time.perf_counter() - t0)
    assert best < 0.03  # ~1.3 ms on one core; loose for a shared CI box


def test_make_segmenter_builds_palette_and_names_the_field_for_bad_choices() -> None:
    assert isinstance(make_segmenter("palette", StackSettings()), PaletteSegmenter)
    with pytest.raises(ConfigError) as err:
        make_segmenter("deeplab", StackSettings())
    assert err.value.field == "social.segmenter" and "palette" in err.value.expected and "sam" in err.value.expected
    with pytest.raises(ConfigError) as err:
        make_segmenter("sam", StackSettings())
    assert err.value.field == "social.sam_dir"


def test_settings_check_the_segmenter_fields() -> None:
    assert StackSettings().social.segmenter == "palette"
    with pytest.raises(ConfigError) as err:
        from_mapping(StackSettings, {"social": {"segmenter": "sam"}})
    assert err.value.field == "social.sam_dir"
    with pytest.raises(ConfigError) as err:
        from_mapping(StackSettings, {"social": {"segmenter": ""}})
    assert err.value.field == "social.segmenter"
    with pytest.raises(ConfigError) as err:
        from_mapping(StackSettings, {"social": {"sam_dir": 3}})
    assert err.value.field == "social.sam_dir"


def test_without_transformers_sam_is_not_available_and_the_error_names_the_extra(monkeypatch) -> None:
    import importlib.util

    from g2nav_safe.social import segment

    assert segment.available_segmenters() == ["palette", "sam"]  # the test install has the extra models
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "transformers" else real(name, *a))
    assert segment.available_segmenters() == ["palette"]
    with pytest.raises(ConfigError) as err:
        make_segmenter("deeplab")
    assert err.value.field == "social.segmenter" and "g2nav-safe[models]" in err.value.expected
