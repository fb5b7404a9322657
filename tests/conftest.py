"""Shared test configuration: a fixed hypothesis profile for CI, and the ETH/UCY data (or a skip)."""

import os

import pytest
from hypothesis import HealthCheck, settings

# CI: derandomised and bounded so that a run is reproducible; dev: more examples.
settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=200, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def replay_data():
    """The ETH/UCY scenes, name -> trajectory file (``$G2NAV_DATA``, else ``shared/data`` above).

    Skips the test, with the reason and how to point ``G2NAV_DATA`` at the data, when
    there are none (a fresh machine without ``../shared``). Use :func:`replay_scene` for
    one scene that may be missing from a partial copy.
    """
    from g2nav_safe.sim.replay import find_replay_data

    data = find_replay_data()
    if not data.scenes:
        pytest.skip(f"ETH/UCY data not found: {data.problem}")
    return data.scenes


def replay_scene(scenes, name):
    """``scenes[name]``, or skip: the scene is not in this copy of the data."""
    if name not in scenes:
        pytest.skip(f"ETH/UCY scene {name!r} not in the data found ({', '.join(sorted(scenes))})")
    return scenes[name]
