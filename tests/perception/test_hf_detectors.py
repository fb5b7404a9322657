"""The ``grounding-dino`` and ``owlv2`` adapters on tiny random-weight models built here (no download).

Each model is built from a config of a few ten thousand parameters, saved with
``save_pretrained`` together with a processor whose tokenizer is made from a vocabulary written
in the test's temporary directory, and loaded back through the detector (the real code path).
The weights are random, so what is checked is the adapter: pre-processing, decoding of known raw
outputs (patched in with a forward hook), thresholds, box scaling to the original image, labels.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the open-set detectors need torch (extra 'models')")
transformers = pytest.importorskip("transformers",
                                   reason="the open-set detectors need transformers (extra 'models')")

from g2nav_safe.config import ModelDetectorSettings, PerceptionSettings, StackSettings
from g2nav_safe.errors import ConfigError, InputError, MissingDependency
from g2nav_safe.perception.detectors import make_detector
from g2nav_safe.perception.detectors.hf import (
    GroundingDinoDetector,
    Owlv2Detector,
    grounding_dino_prompt,
)

WORDS = ("person", "cyclist", "bag", "traffic cone")
H, W = 48, 80  # a non-square image: OWLv2 pads it to 80 x 80


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    # 2 cores shared by many processes: torch's thread pool makes tiny layers 100x slower
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _image(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (H, W, 3), dtype=np.uint8)


def _settings(key: str, directory: str, **models) -> StackSettings:
    return StackSettings(perception=PerceptionSettings(
        vocabulary=WORDS, models=ModelDetectorSettings(**{key: directory}, **models)))


def _save(root, model_class, config, processor) -> str:
    """A random-weight model of ``config`` and ``processor`` saved in ``root/model`` (the layout loaded)."""
    torch.manual_seed(0)
    model_class(config).save_pretrained(root / "model")
    processor.save_pretrained(root / "model")
    return str(root / "model")


@pytest.fixture(scope="module")
def dino_dir(tmp_path_factory) -> str:
    from transformers import (
        BertConfig,
        BertTokenizer,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoProcessor,
        SwinConfig,
    )
    from transformers.models.grounding_dino.image_processing_pil_grounding_dino import (
        GroundingDinoImageProcessorPil,
    )

    root = tmp_path_factory.mktemp("dino")
    words = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", "person", "cyclist", "bag", "traffic", "cone"]
    (root / "vocab.txt").write_text("\n".join(words) + "\n")
    tokenizer = BertTokenizer(vocab=str(root / "vocab.txt"))
    config = GroundingDinoConfig(
        backbone_config=SwinConfig(image_size=32, patch_size=4, embed_dim=8, depths=[1, 1], num_heads=[1, 1],
                                   window_size=2, out_features=["stage1", "stage2"]),
        text_config=BertConfig(vocab_size=len(words), hidden_size=32, num_hidden_layers=1,
                               num_attention_heads=2, intermediate_size=32, max_position_embeddings=32),
        d_model=32, encoder_layers=1, decoder_layers=2, encoder_ffn_dim=32, decoder_ffn_dim=32,
        encoder_attention_heads=2, decoder_attention_heads=2, num_queries=10, num_feature_levels=2,
        encoder_n_points=2, decoder_n_points=2, max_text_len=32)
    processor = GroundingDinoProcessor(
        image_processor=GroundingDinoImageProcessorPil(size={"shortest_edge": 32, "longest_edge": 64}),
        tokenizer=tokenizer)
    return _save(root, GroundingDinoForObjectDetection, config, processor)


@pytest.fixture(scope="module")
def owl_dir(tmp_path_factory) -> str:
    from transformers import CLIPTokenizer, Owlv2Config, Owlv2ForObjectDetection, Owlv2Processor
    from transformers.models.owlv2.image_processing_pil_owlv2 import Owlv2ImageProcessorPil

    root = tmp_path_factory.mktemp("owl")
    # a byte-level BPE vocabulary: letters, then merges building each word; special tokens last
    # (OWL masks a query whose first token id is 0)
    vocab: dict[str, int] = {"!": 0}
    for ch in "abcdefghijklmnopqrstuvwxyz":
        vocab.setdefault(ch, len(vocab))
        vocab.setdefault(ch + "</w>", len(vocab))
    merges: list[str] = []
    for word in " ".join(WORDS).split():
        parts = list(word[:-1]) + [word[-1] + "</w>"]
        while len(parts) > 1:
            merges.append(f"{parts[0]} {parts[1]}")
            vocab.setdefault(parts[0] + parts[1], len(vocab))
            parts = [parts[0] + parts[1]] + parts[2:]
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    (root / "vocab.json").write_text(json.dumps(vocab))
    (root / "merges.txt").write_text("#version: 0.2\n" + "\n".join(dict.fromkeys(merges)) + "\n")
    tokenizer = CLIPTokenizer(vocab=str(root / "vocab.json"), merges=str(root / "merges.txt"),
                              model_max_length=16)
    special = {"bos_token_id": vocab["<|startoftext|>"], "eos_token_id": vocab["<|endoftext|>"],
               "pad_token_id": vocab["<|endoftext|>"]}
    config = Owlv2Config(
        text_config=dict(vocab_size=len(vocab), hidden_size=16, intermediate_size=32, num_hidden_layers=1,
                         num_attention_heads=2, max_position_embeddings=16, **special),
        vision_config={"hidden_size": 16, "intermediate_size": 32, "num_hidden_layers": 1,
                       "num_attention_heads": 2, "image_size": 32, "patch_size": 8},
        projection_dim=16)
    processor = Owlv2Processor(image_processor=Owlv2ImageProcessorPil(size={"height": 32, "width": 32}),
                               tokenizer=tokenizer)
    return _save(root, Owlv2ForObjectDetection, config, processor)


@pytest.fixture(scope="module")
def dino(dino_dir) -> GroundingDinoDetector:
    return GroundingDinoDetector(_settings("grounding_dino_dir", dino_dir, box_threshold=0.3,
                                           text_threshold=0.25))


@pytest.fixture(scope="module")
def owl(owl_dir) -> Owlv2Detector:
    return Owlv2Detector(_settings("owlv2_dir", owl_dir, box_threshold=0.3))


def _detect_with(detector, logits: torch.Tensor, boxes_cxcywh: torch.Tensor):
    """``detector.detect`` on the test image with the model's raw outputs replaced (a forward hook):
    these logits and normalised ``cx, cy, w, h`` boxes for the first queries, nothing for the rest."""
    def hook(module, args, kwargs, output):
        full_logits = torch.full_like(output.logits, -20.0)
        full_logits[0, : logits.shape[0], : logits.shape[1]] = logits
        full_boxes = torch.full_like(output.pred_boxes, 0.5)
        full_boxes[0, : boxes_cxcywh.shape[0]] = boxes_cxcywh
        output.logits, output.pred_boxes = full_logits, full_boxes
        return output

    handle = detector.model.register_forward_hook(hook, with_kwargs=True)
    try:
        return detector.detect(_image(), 0.0)
    finally:
        handle.remove()


def _logit(p: float) -> float:
    return float(np.log(p / (1.0 - p)))


# --- Grounding DINO ---------------------------------------------------------------------------

def test_the_prompt_is_lower_case_phrases_joined_by_dots():
    prompt, spans = grounding_dino_prompt(("Person", "traffic  Cone", "bag"))
    assert prompt == "person . traffic cone . bag ."
    assert [prompt[a:b] for a, b in spans] == ["person", "traffic cone", "bag"]


def test_dino_preprocessing_keeps_the_aspect_and_tokenises_the_prompt(dino):
    inputs = dino.inputs(_image())
    assert tuple(inputs["pixel_values"].shape) == (1, 3, 32, 53)  # shortest edge 32, 80/48 kept
    tokens = dino.processor.tokenizer.convert_ids_to_tokens(inputs["input_ids"][0].tolist())
    assert tokens == ["[CLS]", "person", ".", "cyclist", ".", "bag", ".", "traffic", "cone", ".", "[SEP]"]


def test_dino_decodes_a_known_box_to_original_pixels_with_its_phrase(dino):
    # token positions: 1 person, 3 cyclist, 5 bag, 7-8 traffic cone; separators at 2, 4, 6, 9
    logits = torch.full((4, 11), -20.0)
    logits[0, 5] = _logit(0.9)   # a bag, confident
    logits[1, 8] = _logit(0.6)   # "cone" of "traffic cone"
    logits[2, 1] = _logit(0.2)   # below box_threshold 0.3: dropped
    logits[3, 4] = _logit(0.8)   # only a separator token: no phrase names it, dropped
    boxes = torch.tensor([[0.5, 0.5, 0.2, 0.4], [0.1, 0.9, 0.4, 0.4],
                          [0.5, 0.5, 0.5, 0.5], [0.5, 0.5, 0.1, 0.1]])
    dets = _detect_with(dino, logits, boxes)
    assert [d.label for d in dets] == ["bag", "traffic cone"]
    np.testing.assert_allclose([d.confidence for d in dets], [0.9, 0.6], atol=1e-5)
    # normalised cx, cy, w, h of the ORIGINAL 80 x 48 image (aspect kept, no padding)
    np.testing.assert_allclose(dets[0].box_xyxy, (32.0, 14.4, 48.0, 33.6), atol=1e-3)
    # (-8, 33.6, 24, 52.8) clipped to the image
    np.testing.assert_allclose(dets[1].box_xyxy, (0.0, 33.6, 24.0, 48.0), atol=1e-3)
    assert dets[0].tags == ("bag",) and dets[1].tags[0] == "traffic cone"


def test_dino_text_threshold_decides_whether_a_phrase_names_a_box(dino_dir):
    logits = torch.full((1, 11), -20.0)
    logits[0, 3] = _logit(0.5)  # box score 0.5 > 0.3; cyclist at 0.5
    boxes = torch.tensor([[0.5, 0.5, 0.2, 0.2]])
    for text_threshold, expected in ((0.4, ["cyclist"]), (0.6, [])):
        det = GroundingDinoDetector(_settings("grounding_dino_dir", dino_dir, text_threshold=text_threshold))
        assert [d.label for d in _detect_with(det, logits, boxes)] == expected


def test_dino_forward_on_random_weights_gives_boxes_inside_the_image(dino_dir):
    det = GroundingDinoDetector(_settings("grounding_dino_dir", dino_dir, box_threshold=0.0,
                                          text_threshold=0.0))
    start = time.perf_counter()
    dets = det.detect(_image(1), 0.0)
    assert time.perf_counter() - start < 2.0
    assert dets, "with both thresholds at 0 every query names some phrase"
    for d in dets:
        assert d.label in WORDS
        assert 0.0 <= d.box_xyxy[0] < d.box_xyxy[2] <= W and 0.0 <= d.box_xyxy[1] < d.box_xyxy[3] <= H
    assert sum(p.numel() for p in det.model.parameters()) < 150_000


# --- OWLv2 ------------------------------------------------------------------------------------

def test_owl_preprocessing_pads_to_a_square_and_makes_one_query_per_word(owl):
    inputs = owl.inputs(_image())
    assert tuple(inputs["pixel_values"].shape) == (1, 3, 32, 32)
    assert tuple(inputs["input_ids"].shape) == (len(WORDS), 16)
    assert owl.queries == list(WORDS)


def test_owl_boxes_are_scaled_for_the_padded_square(owl):
    # 16 patches; normalised to the padded 80 x 80 square, not to 80 x 48
    logits = torch.full((3, len(WORDS)), -20.0)
    logits[0, 2] = _logit(0.8)  # bag
    logits[1, 0] = _logit(0.4)  # person
    logits[2, 1] = _logit(0.29)  # cyclist below box_threshold 0.3: dropped
    boxes = torch.tensor([[0.5, 0.25, 0.5, 0.3], [0.25, 0.5, 0.2, 0.5], [0.5, 0.5, 0.2, 0.2]])
    dets = _detect_with(owl, logits, boxes)
    assert [d.label for d in dets] == ["bag", "person"]
    np.testing.assert_allclose([d.confidence for d in dets], [0.8, 0.4], atol=1e-5)
    np.testing.assert_allclose(dets[0].box_xyxy, (20.0, 8.0, 60.0, 32.0), atol=1e-3)
    # (12, 20, 28, 60): y1 beyond the 48 px image (inside the padding), clipped
    np.testing.assert_allclose(dets[1].box_xyxy, (12.0, 20.0, 28.0, 48.0), atol=1e-3)


def test_owl_a_box_wholly_in_the_padding_is_dropped(owl):
    logits = torch.full((1, len(WORDS)), -20.0)
    logits[0, 0] = _logit(0.9)
    # y 60-68 px of the padded 80: below the 48 px image
    assert _detect_with(owl, logits, torch.tensor([[0.5, 0.8, 0.2, 0.1]])) == ()


def test_owl_forward_on_random_weights_is_fast_and_labels_are_words(owl_dir):
    det = Owlv2Detector(_settings("owlv2_dir", owl_dir, box_threshold=0.0))
    start = time.perf_counter()
    dets = det.detect(_image(2), 0.0)
    assert time.perf_counter() - start < 1.0
    assert dets and all(d.label in WORDS for d in dets)
    assert all(0.0 <= d.box_xyxy[0] < d.box_xyxy[2] <= W and 0.0 <= d.box_xyxy[1] < d.box_xyxy[3] <= H
               for d in dets)
    assert sum(p.numel() for p in det.model.parameters()) < 150_000


# --- errors and the registry ------------------------------------------------------------------

@pytest.mark.parametrize("name, key", [("grounding-dino", "grounding_dino_dir"), ("owlv2", "owlv2_dir")])
def test_no_weights_directory_is_a_config_error_saying_nothing_is_downloaded(name, key, tmp_path):
    for directory in ("", str(tmp_path / "missing"), str(tmp_path)):
        with pytest.raises(ConfigError) as err:
            make_detector(name, _settings(key, directory))
        assert err.value.field == f"perception.models.{key}"
        assert "cannot be downloaded" in str(err.value)


def test_a_directory_of_the_wrong_model_is_a_config_error(owl_dir):
    with pytest.raises(ConfigError) as err:
        GroundingDinoDetector(_settings("grounding_dino_dir", owl_dir))
    assert err.value.field == "perception.models.grounding_dino_dir"
    assert "'owlv2'" in str(err.value)


def test_the_registry_builds_both(dino_dir, owl_dir):
    settings = StackSettings(perception=PerceptionSettings(vocabulary=WORDS, models=ModelDetectorSettings(
        grounding_dino_dir=dino_dir, owlv2_dir=owl_dir)))
    assert isinstance(make_detector("grounding-dino", settings), GroundingDinoDetector)
    owl = make_detector("owlv2", settings)
    assert isinstance(owl, Owlv2Detector) and owl.needs_image and owl.name == "owlv2"


@pytest.mark.parametrize("image", [np.zeros((H, W, 3), np.float32), np.zeros((H, W, 4), np.uint8), None])
def test_a_malformed_image_is_an_input_error_naming_it(owl, dino, image):
    for det in (owl, dino):
        with pytest.raises(InputError) as err:
            det.detect(image, 0.0)
        assert err.value.field == "image"


def test_a_too_long_vocabulary_is_a_config_error(dino_dir):
    with pytest.raises(ConfigError) as err:
        GroundingDinoDetector(StackSettings(perception=PerceptionSettings(
            vocabulary=("person",) * 20, models=ModelDetectorSettings(grounding_dino_dir=dino_dir))))
    assert err.value.field == "perception.vocabulary" and "32 text tokens" in str(err.value)


def test_cuda_without_cuda_is_a_config_error(owl_dir, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ConfigError) as err:
        Owlv2Detector(_settings("owlv2_dir", owl_dir, device="cuda"))
    assert err.value.field == "perception.models.device"


def test_missing_transformers_names_the_extra(owl_dir, monkeypatch):
    monkeypatch.setitem(sys.modules, "transformers", None)
    with pytest.raises(MissingDependency) as err:
        Owlv2Detector(_settings("owlv2_dir", owl_dir))
    assert err.value.extra == "models" and "g2nav-safe[models]" in str(err.value)
