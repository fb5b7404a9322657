"""Open-set detectors through ``transformers``: ``grounding-dino`` and ``owlv2`` (extra ``models``).

Both take the open-set vocabulary (``perception.vocabulary``) as their text prompt and find
boxes of those words in a camera image. Weights come from a local directory in the
transformers layout (``config.json``, the weights, the processor's files), named by
``perception.models.grounding_dino_dir`` / ``owlv2_dir``: nothing is downloaded at run time
(the directories are loaded with ``local_files_only``). One image:

1. pre-processing by the model's own processor (``AutoProcessor``): resizing, normalising,
   tokenising the prompt;
2. the forward pass under ``torch.inference_mode()`` on ``perception.models.device``;
3. post-processing by the processor's own functions, with the boxes scaled to the ORIGINAL
   image size, then clipped to the image:

   - Grounding DINO (Liu et al. 2023): the prompt is the lower-case vocabulary phrases joined
     with ``" . "`` and ending with ``" ."`` (``"person . cyclist . bag ."``);
     ``post_process_grounded_object_detection`` keeps the queries whose best token
     probability exceeds ``box_threshold`` (that probability is the confidence) and scales the
     normalised ``cx, cy, w, h`` by the image's width and height. The processor's text label
     joins every token above ``text_threshold``, possibly of several phrases; the label here is
     the vocabulary phrase whose tokens score highest (its best token), and a box whose phrases
     all stay at or below ``text_threshold`` is dropped (no phrase names it);
   - OWLv2 (Minderer et al. 2023): one text query per vocabulary word;
     ``post_process_grounded_object_detection`` keeps the boxes whose best query's sigmoid
     score exceeds ``box_threshold``; the label is that query's word. OWLv2 pads the image to
     a square (bottom and right) before resizing, so its normalised boxes are fractions of the
     padded side ``max(H, W)``, not of ``W`` and ``H``: the processor's scaling accounts for it
     when given the original ``(H, W)`` (the tests check it on a non-square image).

Labels are vocabulary words; tags are the vocabulary words the label means
(:class:`~g2nav_safe.perception.detectors.tags.VocabularyTagger`). Images are RGB ``(H, W, 3)``
uint8 (the models were trained on RGB).

torch and transformers are imported when a detector is built, so this module imports without
them; building one without them raises :class:`~g2nav_safe.errors.MissingDependency` naming the
extra ``models``. Tested on tiny random-weight models built from configs in the tests
(``tests/perception/test_hf_detectors.py``), which checks the adapter, not the models' accuracy.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from g2nav_safe.config import StackSettings
from g2nav_safe.errors import ConfigError, InputError, MissingDependency
from g2nav_safe.perception.detectors.base import check_image
from g2nav_safe.perception.detectors.tags import VocabularyTagger
from g2nav_safe.perception.types import Detection

__all__ = ["GroundingDinoDetector", "Owlv2Detector", "grounding_dino_prompt"]

logger = logging.getLogger(__name__)


def _import_backend(feature: str) -> tuple[Any, Any]:
    """``(torch, transformers)``, or MissingDependency naming the extra ``models``."""
    try:
        import torch
    except ImportError as exc:
        raise MissingDependency(feature, "torch", "models") from exc
    try:
        import transformers
    except ImportError as exc:
        raise MissingDependency(feature, "transformers", "models") from exc
    return torch, transformers


def grounding_dino_prompt(vocabulary: tuple[str, ...]) -> tuple[str, list[tuple[int, int]]]:
    """The Grounding DINO text prompt of ``vocabulary`` and each phrase's character span in it.

    ``("Person", "traffic cone")`` -> ``("person . traffic cone .", [(0, 6), (9, 21)])``.
    """
    phrases = [" ".join(w.lower().split()) for w in vocabulary]
    spans, start = [], 0
    for phrase in phrases:
        spans.append((start, start + len(phrase)))
        start += len(phrase) + 3  # " . "
    return " . ".join(phrases) + " .", spans


def _check_stamp(stamp_s: Any) -> None:
    if not isinstance(stamp_s, (int, float)) or isinstance(stamp_s, bool) or not math.isfinite(stamp_s):
        raise InputError("stamp_s", "a finite time [s]", repr(stamp_s))


class _TransformersDetector:
    """What the two detectors share: loading from a local directory, the checks, box clipping.

    Subclasses set ``name``, ``_dir_setting``, ``_model_type`` (of ``config.json``), ``_model_class``
    and implement ``_prepare`` (the prompt) and ``_decode`` (processor outputs ->
    ``(box, score, vocabulary index)``).

    Attributes:
        model: the transformers model (in eval mode, on ``device``).
        processor: its processor.
        vocabulary: the words it looks for (``perception.vocabulary``).
        device: ``"cpu"`` or ``"cuda"``.
    """

    name = ""
    needs_image = True
    _dir_setting = ""
    _model_type = ""
    _model_class = ""
    _kind = ""

    def __init__(self, settings: StackSettings | None = None, camera: Any = None) -> None:
        settings = StackSettings() if settings is None else settings
        models = settings.perception.models
        field = f"perception.models.{self._dir_setting}"
        directory = getattr(models, self._dir_setting)
        cannot = "weights cannot be downloaded at run time"
        if not directory:
            raise ConfigError(field, directory, f"the local directory of a {self._kind} model in the "
                              f"transformers layout (config.json, weights, processor files); {cannot}")
        path = Path(directory).expanduser()
        if not (path / "config.json").is_file():
            raise ConfigError(field, directory, f"an existing directory holding a {self._kind} model's "
                              f"config.json (transformers layout); {cannot}")
        try:
            model_type = json.loads((path / "config.json").read_text()).get("model_type")
        except (OSError, ValueError, AttributeError) as exc:
            raise ConfigError(field, directory, f"a directory whose config.json parses ({exc})") from exc
        if model_type != self._model_type:  # else transformers builds a full-size random model from it
            raise ConfigError(field, directory, f"a {self._kind} model directory (config.json model_type "
                              f"{self._model_type!r}, got {model_type!r})")
        torch, transformers = _import_backend(f"detector {self.name!r}")
        if models.device == "cuda" and not torch.cuda.is_available():
            raise ConfigError("perception.models.device", models.device, "cpu (CUDA is not available here)")
        self._torch = torch
        self.device = models.device
        self.vocabulary = tuple(settings.perception.vocabulary)
        self.box_threshold = float(models.box_threshold)
        self.text_threshold = float(models.text_threshold)
        try:
            self.processor = transformers.AutoProcessor.from_pretrained(str(path), local_files_only=True)
            model = getattr(transformers, self._model_class).from_pretrained(str(path), local_files_only=True)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(field, directory, f"a directory holding a {self._kind} model and its processor "
                              f"({type(exc).__name__}: {str(exc)[:200]}); {cannot}") from exc
        self.model = model.eval().to(self.device)
        self._tagger = VocabularyTagger(self.vocabulary)
        self._prepare()
        logger.info("detector %s: %s from %s on %s, %d words", self.name, self._model_class, path,
                    self.device, len(self.vocabulary))

    def _prepare(self) -> None:
        raise NotImplementedError

    def inputs(self, image: NDArray[np.uint8]) -> Any:
        """The model's inputs for ``image`` (the processor's ``BatchFeature``, on the device).

        Raises:
            InputError: ``image`` is not an ``(H, W, 3)`` uint8 array (field ``image``).
        """
        raise NotImplementedError

    def _decode(self, outputs: Any, inputs: Any, height: int, width: int) -> list[tuple[Any, float, int]]:
        raise NotImplementedError

    def detect(self, image: NDArray[np.uint8], stamp_s: float) -> tuple[Detection, ...]:
        """The vocabulary's objects in ``image``, best first.

        Args:
            image: ``(H, W, 3)`` uint8 RGB (or grey ``(H, W)``).
            stamp_s: acquisition time of the image [s] (not used).

        Returns:
            One :class:`Detection` per kept box: the box [px] in ``image`` (clipped to it), the
            vocabulary word, the model's score as confidence, tags from the vocabulary.

        Raises:
            InputError: ``image`` is not an ``(H, W, 3)`` uint8 array (field ``image``), or
                ``stamp_s`` is not a finite time.
        """
        image = check_image(image, "image")
        _check_stamp(stamp_s)
        height, width = image.shape[:2]
        inputs = self.inputs(image)
        with self._torch.inference_mode():
            outputs = self.model(**inputs)
        out = []
        for box, score, index in self._decode(outputs, inputs, height, width):
            x0, y0, x1, y1 = (float(v) for v in np.asarray(box, dtype=float).tolist())
            if not all(math.isfinite(v) for v in (x0, y0, x1, y1, score)):
                continue
            clipped = (min(max(x0, 0.0), width), min(max(y0, 0.0), height),
                       min(max(x1, 0.0), width), min(max(y1, 0.0), height))
            if clipped[2] <= clipped[0] or clipped[3] <= clipped[1]:
                continue  # degenerate, or wholly outside the image
            det = Detection(clipped, self.vocabulary[index], min(max(float(score), 0.0), 1.0))
            out.append(Detection(det.box_xyxy, det.label, det.confidence, tags=self._tagger.tags(det)))
        out.sort(key=lambda d: -d.confidence)
        return tuple(out)


class GroundingDinoDetector(_TransformersDetector):
    """Grounding DINO (``GroundingDinoForObjectDetection``) with the vocabulary as its prompt.

    Args:
        settings: the stack's settings: ``perception.models`` (``grounding_dino_dir``,
            ``box_threshold``, ``text_threshold``, ``device``) and ``perception.vocabulary``.
        camera: the camera model; not used (the registry passes it to every detector).

    Attributes:
        prompt: the text prompt (see :func:`grounding_dino_prompt`).

    Raises:
        ConfigError: ``grounding_dino_dir`` is empty, not a model directory, or does not load;
            ``device`` is ``cuda`` without CUDA; the prompt is longer than the model's text input.
        MissingDependency: torch or transformers is not installed (extra ``models``).
    """

    name = "grounding-dino"
    _dir_setting = "grounding_dino_dir"
    _model_type = "grounding-dino"
    _model_class = "GroundingDinoForObjectDetection"
    _kind = "Grounding DINO"

    def _prepare(self) -> None:
        self.prompt, spans = grounding_dino_prompt(self.vocabulary)
        encoded = self.processor.tokenizer(self.prompt, return_offsets_mapping=True)
        ids, offsets = encoded["input_ids"], encoded["offset_mapping"]
        max_len = int(getattr(self.model.config, "max_text_len", len(ids)))
        if len(ids) > max_len:
            raise ConfigError("perception.vocabulary", self.vocabulary, f"a vocabulary whose prompt fits "
                              f"the model's {max_len} text tokens (it takes {len(ids)})")
        # token position -> vocabulary index (-1: separators and special tokens)
        phrase_of = np.full(max_len, -1, dtype=int)
        for pos, (a, b) in enumerate(offsets):
            for k, (s, e) in enumerate(spans):
                if b > a >= s and b <= e:
                    phrase_of[pos] = k
        self._ids = list(ids)
        self._phrase_of = phrase_of

    def inputs(self, image: NDArray[np.uint8]) -> Any:
        image = check_image(image, "image")
        return self.processor(images=image, text=self.prompt, return_tensors="pt").to(self.device)

    def _decode(self, outputs: Any, inputs: Any, height: int, width: int) -> list[tuple[Any, float, int]]:
        torch = self._torch
        results = self.processor.post_process_grounded_object_detection(
            outputs, inputs["input_ids"], threshold=self.box_threshold, text_threshold=self.text_threshold,
            target_sizes=[(height, width)])[0]
        probs = torch.sigmoid(outputs.logits[0]).float().cpu().numpy()  # (queries, text tokens)
        kept = probs.max(axis=1) > self.box_threshold  # the processor's own rule, to find each box's row
        rows = probs[kept]
        boxes = results["boxes"].float().cpu().numpy()
        scores = results["scores"].float().cpu().numpy()
        if len(rows) != len(boxes):  # a processor whose keep rule differs: labels would be misattributed
            raise RuntimeError(f"grounding-dino: the processor kept {len(boxes)} boxes, "
                               f"the score rule {len(rows)}")
        phrase_of = self._phrase_of[: rows.shape[1]]
        out = []
        for row, box, score in zip(rows, boxes, scores):
            best_index, best_p = -1, self.text_threshold
            for k in range(len(self.vocabulary)):
                tokens = row[: len(phrase_of)][phrase_of == k]
                if tokens.size and float(tokens.max()) > best_p:
                    best_index, best_p = k, float(tokens.max())
            if best_index >= 0:
                out.append((box, float(score), best_index))
        return out


class Owlv2Detector(_TransformersDetector):
    """OWLv2 (``Owlv2ForObjectDetection``) with one text query per vocabulary word.

    Args:
        settings: the stack's settings: ``perception.models`` (``owlv2_dir``, ``box_threshold``,
            ``device``; ``text_threshold`` is not used) and ``perception.vocabulary``.
        camera: the camera model; not used (the registry passes it to every detector).

    Raises:
        ConfigError: ``owlv2_dir`` is empty, not a model directory, or does not load; ``device``
            is ``cuda`` without CUDA.
        MissingDependency: torch or transformers is not installed (extra ``models``).
    """

    name = "owlv2"
    _dir_setting = "owlv2_dir"
    _model_type = "owlv2"
    _model_class = "Owlv2ForObjectDetection"
    _kind = "OWLv2"

    def _prepare(self) -> None:
        self.queries = [" ".join(w.lower().split()) for w in self.vocabulary]

    def inputs(self, image: NDArray[np.uint8]) -> Any:
        image = check_image(image, "image")
        return self.processor(text=[self.queries], images=image, return_tensors="pt").to(self.device)

    def _decode(self, outputs: Any, inputs: Any, height: int, width: int) -> list[tuple[Any, float, int]]:
        results = self.processor.post_process_grounded_object_detection(
            outputs, threshold=self.box_threshold, target_sizes=[(height, width)],
            text_labels=[self.queries])[0]
        boxes = results["boxes"].float().cpu().numpy()
        scores = results["scores"].float().cpu().numpy()
        labels = [int(v) for v in results["labels"].cpu().numpy().tolist()]
        return [(b, float(s), k) for b, s, k in zip(boxes, scores, labels) if 0 <= k < len(self.vocabulary)]
