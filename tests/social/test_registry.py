"""The social backend registry: names, ``none``, unknown names, missing extras, construction."""

from __future__ import annotations

from typing import Any

import pytest

from g2nav_safe.config import StackSettings, from_mapping
from g2nav_safe.errors import ConfigError, LazyClass, MissingDependency
from g2nav_safe.social import registry
from g2nav_safe.social.types import SocialBackend, SocialReply, SocialRequest


class RecordingBackend:
    """A stand-in backend that keeps what it was built with."""

    name = "recording"

    def __init__(self, settings: StackSettings, camera: Any = None) -> None:
        self.settings = settings
        self.camera = camera

    def assess(self, request: SocialRequest) -> SocialReply:
        return SocialReply(request_stamp_s=request.stamp_s, backend=self.name)


def test_every_issue_name_is_registered_and_none_is_always_available():
    assert set(registry.known_backends()) == {"embedded", "openai", "ollama", "none"}
    avail = registry.available_backends()
    assert isinstance(avail, tuple) and "none" in avail and "embedded" in avail


def test_none_builds_no_backend():
    assert registry.make_backend("none") is None
    assert registry.make_backend("none", StackSettings(), camera=object()) is None


@pytest.mark.parametrize("name", ["gpt", "", "Embedded", None, 3])
def test_an_unknown_name_is_a_config_error_naming_the_field_and_listing_the_available(name):
    with pytest.raises(registry.BackendNotFound) as exc:
        registry.make_backend(name)
    err = exc.value
    assert isinstance(err, ConfigError) and err.field == "social.backend" and err.value == name
    msg = str(err)
    assert msg.startswith("social.backend: unknown social backend")
    for avail in registry.available_backends():
        assert avail in msg


def test_the_field_of_the_error_is_where_the_name_came_from():
    with pytest.raises(registry.BackendNotFound, match=r"^--social: unknown social backend 'x'") as exc:
        registry.make_backend("x", field="--social")
    assert exc.value.field == "--social"


def test_a_backend_whose_extra_is_missing_is_not_available_and_names_the_extra(monkeypatch):
    monkeypatch.setitem(registry._REGISTRY, "openai", LazyClass("g2nav_safe.social.backends.openai_backend",
                                                                "OpenAIBackend", "vlm", "no_such_module_xyz"))
    assert "openai" in registry.known_backends() and "openai" not in registry.available_backends()
    registry.check_backend_name("openai")  # known: the name itself is fine
    with pytest.raises(MissingDependency, match=r"social backend 'openai'.*g2nav-safe\[vlm\]"):
        registry.make_backend("openai", StackSettings())
    with pytest.raises(registry.BackendNotFound, match=r"not installed: openai \(pip install 'g2nav-safe\[vlm\]'\)"):
        registry.make_backend("nope")


def test_a_backend_is_built_with_the_settings_and_the_camera(monkeypatch):
    monkeypatch.setitem(registry._REGISTRY, "recording", LazyClass(__name__, "RecordingBackend", "core", "numpy"))
    settings = from_mapping(StackSettings, {"social": {"rate_hz": 2.0}})
    camera = object()
    backend = registry.make_backend("recording", settings, camera=camera)
    assert isinstance(backend, RecordingBackend) and isinstance(backend, SocialBackend)
    assert backend.settings is settings and backend.camera is camera
    default = registry.make_backend("recording")
    assert isinstance(default, RecordingBackend) and default.settings == StackSettings() and default.camera is None


def test_the_embedded_reasoner_is_built_by_name_with_the_camera():
    from g2nav_safe.perception.camera_model import CameraModel
    from g2nav_safe.social.backends.embedded import EmbeddedReasoner

    camera = CameraModel.from_settings(StackSettings().perception.camera)
    backend = registry.make_backend("embedded", camera=camera)
    assert isinstance(backend, EmbeddedReasoner) and backend.name == "embedded" and backend.camera is camera
    assert registry.make_backend(StackSettings().social.backend) is not None  # the default backend builds
