"""``g2nav-safe vlm-check`` against the loopback model server: one rendered scene out, the parsed reply printed;
exit 0 parsed, 1 the call failed, 2 bad arguments."""

from __future__ import annotations

import json

import pytest

from g2nav_safe.cli import main, vlm_check_request
from g2nav_safe.config import StackSettings
from g2nav_safe.sim import runner
from g2nav_safe.sim.scenarios import build_scenario
from tests.social.fake_server import FakeModelServer, Scripted, closed_port

pytest.importorskip("openai")

AT_S = "0.5"  # two images (t = 0 and 0.5 s): the scene builds in well under a second


def crossing_ids() -> list[int]:
    request = vlm_check_request(build_scenario("crossing", seed=1), StackSettings(), seed=1, at_s=float(AT_S))
    return [int(o.object_id) for o in request.objects]


def test_a_carriers_box_is_its_person_shapes_never_its_bags(monkeypatch: pytest.MonkeyPatch) -> None:
    """swinging-bag: the bag shares its carrier's owner id; the request (the loop's code) gives the carrier
    the person shape's box in every image, the bag's box nowhere."""
    sensed: list[tuple[float, object]] = []
    sense = runner.Simulation.sense

    def spy(self: runner.Simulation, *args: object, **kwargs: object) -> object:
        frame = sense(self, *args, **kwargs)
        sensed.append((self.time_s, frame.truth))
        return frame
    monkeypatch.setattr(runner.Simulation, "sense", spy)
    request = vlm_check_request(build_scenario("swinging-bag", seed=0), StackSettings(), seed=0, at_s=2.0)

    def boxes(truth: object, kind: str) -> dict[int, tuple[float, ...]]:
        shapes = truth.shapes  # type: ignore[attr-defined]
        return {int(shapes.owner[b.shape_index]): tuple(b.box_xyxy) for b in truth.boxes  # type: ignore[attr-defined]
                if shapes.kind[b.shape_index] == kind}
    assert len(sensed) == len(request.images) == 3
    last = sensed[-1][1]
    carriers = set(boxes(last, "person")) & set(boxes(last, "bag"))
    assert carriers, "the bag and its carrier should both be in view"
    by_id = {int(o.object_id): o for o in request.objects}
    for c in carriers:
        assert by_id[c].box_xyxy == pytest.approx(boxes(last, "person")[c])
        assert by_id[c].box_xyxy != pytest.approx(boxes(last, "bag")[c])
        want = [(t, boxes(truth, "person")[c]) for t, truth in sensed if c in boxes(truth, "person")]
        got = request.box_history[c]
        assert [t for t, _ in got] == pytest.approx([t for t, _ in want])
        assert all(g == pytest.approx(w) for (_, g), (_, w) in zip(got, want))
    assert set(request.box_history) <= set(by_id)  # only the request's tracks, no bag of its own
    assert request.image_stamps_s == pytest.approx([t for t, _ in sensed])


@pytest.mark.parametrize("backend", ["openai", "ollama"])
def test_prints_the_parsed_reply_and_writes_json(backend: str, tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    ids = crossing_ids()
    assert ids, "the crossing scene should show people"
    reply = {"objects": [{"id": ids[0], "score": 4.5, "heading_ok": False, "reason": "crossing ahead"},
                         {"id": 999, "score": 1}], "traversable": ["floor"], "non_traversable": ["grass"]}
    out_json = tmp_path / "reply.json"
    with FakeModelServer(default=Scripted(text=json.dumps(reply))) as srv:
        url = srv.openai_url if backend == "openai" else srv.url
        status = main(["vlm-check", "--vlm-url", url, "--vlm-model", "tiny-vlm", "--backend", backend,
                       "--scenario", "crossing", "--seed", "1", "--at-s", AT_S, "--json", str(out_json)])
    out = capsys.readouterr().out
    assert status == 0
    (rec,) = srv.requests
    assert rec.body["model"] == "tiny-vlm"
    images = (rec.body["messages"][1]["images"] if backend == "ollama"
              else [p for p in rec.body["messages"][1]["content"] if p["type"] == "image_url"])
    assert len(images) == 2
    row = next(line for line in out.splitlines() if line.split()[:1] == [str(ids[0])])
    assert "4.5" in row and "NO" in row and "crossing ahead" in row  # heading_ok false shows as NO
    assert "id 999 was not in the request" in out and "reply parsed in" in out
    assert "traversable: floor; non-traversable: grass" in out
    data = json.loads(out_json.read_text())
    assert data["ok"] is True and data["objects"] == ids and data["backend"] == backend
    assert [a["object_id"] for a in data["assessments"]] == [ids[0]]
    assert data["rejected"][0]["what"] == "objects[1].id"


def test_a_failed_call_exits_1_with_the_reason(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "vlm.yaml"
    config.write_text("social:\n  server:\n    max_retries: 0\n    timeout_s: 1.0\n")
    status = main(["vlm-check", "--vlm-url", f"http://127.0.0.1:{closed_port()}/v1", "--vlm-model", "m",
                   "--at-s", "0", "--config", str(config)])
    out = capsys.readouterr().out
    assert status == 1 and "call failed after" in out and "connection" in out


def test_a_server_error_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    with FakeModelServer(default=Scripted(status=401)) as srv:
        status = main(["vlm-check", "--vlm-url", srv.url, "--vlm-model", "m", "--backend", "ollama", "--at-s", "0"])
    assert status == 1 and "HTTP 401" in capsys.readouterr().out and len(srv.requests) == 1


@pytest.mark.parametrize(("override", "needle"), [
    ({"--seed": "-1"}, "--seed"),
    ({"--at-s": "100"}, "--at-s"),
    ({"--vlm-url": "ftp://host/v1"}, "social.server.base_url"),
    ({"--vlm-model": ""}, "--vlm-model"),
    ({"--scenario": "no-such-scenario"}, "no-such-scenario"),
])
def test_bad_arguments_exit_2_with_one_line(override: dict[str, str], needle: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    options = {"--vlm-url": "http://127.0.0.1:9/v1", "--vlm-model": "m", **override}
    assert main(["vlm-check", *(x for kv in options.items() for x in kv)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and needle in err


@pytest.mark.parametrize("argv", [["--vlm-model", "m"], ["--vlm-url", "http://127.0.0.1:9", "--vlm-model", "m",
                                                        "--backend", "embedded"]])
def test_usage_errors_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["vlm-check", *argv])
    assert info.value.code == 2 and "vlm-check" in capsys.readouterr().err


def test_unset_key_variable_exits_2_naming_the_setting(tmp_path, monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv("G2NAV_TEST_NO_SUCH_KEY", raising=False)
    config = tmp_path / "key.yaml"
    config.write_text("social:\n  server:\n    api_key_env: G2NAV_TEST_NO_SUCH_KEY\n")
    assert main(["vlm-check", "--vlm-url", "http://127.0.0.1:9/v1", "--vlm-model", "m", "--config", str(config)]) == 2
    assert "social.server.api_key_env" in capsys.readouterr().err
