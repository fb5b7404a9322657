"""SamSegmenter on a tiny random-weight SAM built here (no download): shapes, dtype, label ids, speed."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.errors import ConfigError, InputError
from g2nav_safe.social.segment import LABEL_NAMES, SamSegmenter, Segmenter, label_id, make_segmenter

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")

#: the tiny model's input side [px] (the processor pads to it; real SAM uses 1024)
SIDE = 64


@pytest.fixture(scope="module")
def sam_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A SAM with random weights, a few thousand parameters, saved in the save_pretrained layout."""
    from transformers import SamConfig, SamModel, SamProcessor
    from transformers.models.sam.image_processing_pil_sam import SamImageProcessorPil

    config = SamConfig(
        vision_config={"hidden_size": 32, "output_channels": 16, "num_hidden_layers": 2, "num_attention_heads": 2,
                       "image_size": SIDE, "patch_size": 16, "window_size": 2, "global_attn_indexes": [1],
                       "mlp_dim": 64, "num_pos_feats": 8},
        prompt_encoder_config={"hidden_size": 16, "image_size": SIDE, "patch_size": 16, "mask_input_channels": 4},
        mask_decoder_config={"hidden_size": 16, "mlp_dim": 32, "num_hidden_layers": 2, "num_attention_heads": 2,
                             "iou_head_hidden_dim": 16})
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("tiny_sam")
    SamModel(config).save_pretrained(path)
    processor = SamProcessor(image_processor=SamImageProcessorPil(size={"longest_edge": SIDE},
                                                                  pad_size={"height": SIDE, "width": SIDE}))
    processor.save_pretrained(path)
    return path


def _image(height: int = 48, width: int = 80, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


def _reference_mask(path: Path, image: np.ndarray, points: list[list[float]]) -> np.ndarray:
    """The highest-IoU mask of SAM's own pipeline for these points, at the input's size."""
    from transformers import SamModel, SamProcessor

    model, processor = SamModel.from_pretrained(path).eval(), SamProcessor.from_pretrained(path)
    inputs = processor(images=image, input_points=[[points]], return_tensors="pt")
    with torch.no_grad():
        out = model(**inputs, multimask_output=True)
    masks = processor.image_processor.post_process_masks(out.pred_masks, inputs["original_sizes"],
                                                         inputs["reshaped_input_sizes"])
    return masks[0][0, int(out.iou_scores[0, 0].argmax())].numpy()


def test_sam_labels_the_prompted_ground_region_floor_at_the_inputs_size(sam_dir: Path) -> None:
    seg = SamSegmenter(sam_dir)
    assert isinstance(seg, Segmenter) and seg.name == "sam"
    image = _image()
    labels, names = seg.segment(image)
    assert labels.shape == image.shape[:2] and labels.dtype == np.int16 and names == LABEL_NAMES
    assert set(np.unique(labels).tolist()) == {-1, label_id("floor")}  # this seed's model gives both
    expected = _reference_mask(sam_dir, image, seg.prompt_points(*image.shape[:2]))
    assert expected.shape == image.shape[:2]
    assert np.array_equal(labels == label_id("floor"), expected)
    assert np.array_equal(seg.segment(image)[0], labels)  # deterministic


def test_sam_prompt_points_sit_at_the_bottom_centre(sam_dir: Path) -> None:
    points = np.array(SamSegmenter(sam_dir).prompt_points(480, 640))
    assert (points[:, 1] > 0.85 * 479).all()
    assert (np.abs(points[:, 0] - 319.5) < 0.15 * 640).all()


@pytest.mark.parametrize("shape", [(48, 80), (120, 90), (37, 37)])
def test_sam_mask_is_the_size_of_any_input(sam_dir: Path, shape: tuple[int, int]) -> None:
    labels, _ = SamSegmenter(sam_dir).segment(_image(*shape))
    assert labels.shape == shape


def test_a_sam_forward_pass_is_well_under_a_few_seconds(sam_dir: Path) -> None:
    seg = SamSegmenter(sam_dir)
    image = _image(240, 320)
    seg.segment(image)  # warm-up
    t0 = time.perf_counter()
    seg.segment(image)
    assert time.perf_counter() - t0 < 2.0


def test_sam_rejects_a_bad_image_and_a_missing_directory(sam_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(InputError) as err:
        SamSegmenter(sam_dir).segment(np.zeros((8, 8), np.uint8))
    assert err.value.field == "image"
    with pytest.raises(ConfigError) as err:
        SamSegmenter(tmp_path / "nowhere")
    assert err.value.field == "social.sam_dir"
    with pytest.raises(ConfigError) as err:
        SamSegmenter(tmp_path)  # a directory without weights
    assert err.value.field == "social.sam_dir"


def test_make_segmenter_builds_sam_from_the_settings(sam_dir: Path) -> None:
    settings = from_mapping(StackSettings, {"social": {"segmenter": "sam", "sam_dir": str(sam_dir)}})
    seg = make_segmenter(settings.social.segmenter, settings)
    assert isinstance(seg, SamSegmenter)
    assert seg.segment(_image())[0].shape == (48, 80)
