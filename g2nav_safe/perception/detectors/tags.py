"""Tags: the open-set words attached to a detection, for the stages after perception.

The paper tags each object with RAM++ (an open-set image tagger). RAM++ is not installable
here (no weights, no package on the registries this project uses), so the default
:class:`Tagger` is :class:`VocabularyTagger`: the configured vocabulary
(``perception.vocabulary``) matched against the detection's label through a table of
synonyms (``pedestrian`` -> ``person``, ``suitcase`` -> ``bag``, ...). The social-context stage
(issue 12) may supply tags from a model instead, through the same protocol.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from typing import Any, Protocol, runtime_checkable

from g2nav_safe.errors import InputError
from g2nav_safe.perception.types import Detection

__all__ = ["SYNONYMS", "Tagger", "VocabularyTagger", "canonical_label"]

#: canonical word -> the words that mean it (lower case); a label matches a vocabulary word when
#: the label, or one of its words, is that word or one of its synonyms
SYNONYMS: Mapping[str, tuple[str, ...]] = {
    "person": ("pedestrian", "people", "human", "man", "woman", "child", "kid", "walker", "person sitting"),
    "cyclist": ("bicycle", "bicyclist", "bike", "biker", "rider"),
    "bag": ("suitcase", "backpack", "handbag", "luggage", "briefcase", "rucksack"),
    "stroller": ("pram", "pushchair", "buggy", "baby carriage"),
    "wheelchair": ("mobility scooter",),
    "dog": ("puppy",),
    "pole": ("post", "bollard", "pillar", "lamppost", "traffic cone"),
    "car": ("vehicle", "van", "truck", "bus", "automobile", "taxi"),
}

_WORD = re.compile(r"[a-z0-9]+")


def _normal(text: str) -> str:
    return " ".join(_WORD.findall(text.lower()))


_CANONICAL: dict[str, str] = {}
for _canon, _words in SYNONYMS.items():
    _CANONICAL[_canon] = _canon
    for _w in _words:
        _CANONICAL.setdefault(_normal(_w), _canon)


def _phrases(label: str) -> list[str]:
    """The label, its words and its two-word runs (normalised), longest first."""
    words = _normal(label).split()
    runs = [" ".join(words)] + [" ".join(words[i:i + 2]) for i in range(len(words) - 1)] + words
    return [r for r in runs if r]


def canonical_label(label: str) -> str:
    """The canonical word of ``label`` (``"Pedestrian"`` -> ``"person"``), else the normalised label.

    A phrase (an open-set detector's ``"a person walking"``) maps through its first word that has one.
    """
    for phrase in _phrases(label):
        if phrase in _CANONICAL:
            return _CANONICAL[phrase]
        if phrase.endswith("s") and phrase[:-1] in _CANONICAL:  # a plural
            return _CANONICAL[phrase[:-1]]
    return _normal(label)


@runtime_checkable
class Tagger(Protocol):
    """Attaches open-set tags to a detection."""

    def tags(self, detection: Detection, image: Any = None) -> tuple[str, ...]:
        """The tags of ``detection`` (the label first), optionally looking at the image it came from."""
        ...


class VocabularyTagger:
    """The default tagger: the vocabulary words a detection's label means.

    ``tags(d)`` is ``d.label`` followed by every vocabulary word whose canonical word (see
    :data:`SYNONYMS`) is the label's, in vocabulary order, without repeats: with the default
    vocabulary, ``"pedestrian"`` -> ``("pedestrian", "person")``, ``"suitcase"`` ->
    ``("suitcase", "bag")``, ``"person"`` -> ``("person",)``, ``"bench"`` -> ``("bench",)``.

    Args:
        vocabulary: the open-set vocabulary (``perception.vocabulary``).

    Raises:
        InputError: ``vocabulary`` is not a list of non-empty strings.
    """

    def __init__(self, vocabulary: Iterable[str]) -> None:
        if isinstance(vocabulary, str):
            raise InputError("vocabulary", "a list of words", f"a string {vocabulary!r}")
        words = tuple(vocabulary)
        if not all(isinstance(w, str) and w.strip() for w in words):
            raise InputError("vocabulary", "a list of non-empty words", repr(words)[:80])
        self.vocabulary = words
        self._canon = [canonical_label(w) for w in words]

    def tags(self, detection: Detection, image: Any = None) -> tuple[str, ...]:
        """``detection.label`` and the vocabulary words it means (``image`` is not read)."""
        if not isinstance(detection, Detection):
            raise InputError("detection", "a Detection", f"got {type(detection).__name__}")
        canon = canonical_label(detection.label)
        out = [detection.label]
        for word, wc in zip(self.vocabulary, self._canon):
            if wc == canon and word not in out:
                out.append(word)
        return tuple(out)
