"""Check the names in the settings against the registries that own them.

:mod:`g2nav_safe.config` checks structure only (types, ranges, lists of distinct
strings); the guard registry (:mod:`guards.registry`) and the planner registry
(:mod:`planners`) decide which names exist. :func:`validate_names` asks both, so a
settings file naming an unknown stage or planner is refused when it is loaded
(:func:`g2nav_safe.config.load_settings`, ``g2nav-safe config``, ``g2nav-safe run``),
not only when the stack is built.

This module imports the registries, which import :mod:`g2nav_safe.config`; the config
module imports this one only inside :func:`~g2nav_safe.config.load_settings`.
"""

from __future__ import annotations

from g2nav_safe.config import StackSettings

__all__ = ["validate_names"]


def validate_names(settings: StackSettings) -> None:
    """Refuse unknown guard-stage or planner names, and a guard order the chain cannot run.

    Raises:
        guards.registry.GuardNotFound: an unknown ``guards.stages[i]`` (a ConfigError
            naming the field and listing the available guards).
        guards.registry.StageOrderError: ``cbf`` is not the last of ``guards.stages``.
        g2nav_safe.social.registry.BackendNotFound: an unknown ``social.backend`` (a ConfigError listing
            the available social-context backends).
        g2nav_safe.errors.ConfigError: ``memory.enabled`` is false while ``guards.stages`` holds
            ``blind_zone`` (which reads the obstacle memory).
        planners.UnknownPlanner: an unknown ``planner.name`` or ``planner.fallback[i]``
            (a ConfigError naming the field and listing the available planners).
        guards.cbf.backends.QpBackendNotFound: with a ``cbf`` stage, an unknown
            ``cbf.solver`` (listing the available QP backends).
    """
    from guards.registry import check_stages
    from planners import check_planner_names

    check_stages(settings.guards.stages, "guards.stages")
    if "blind_zone" in settings.guards.stages:
        from guards.blind_zone import check_memory_enabled

        check_memory_enabled(settings)  # the stage reads the obstacle memory: memory.enabled must be true
    check_planner_names(settings.planner)
    from g2nav_safe.social.registry import check_backend_name

    check_backend_name(settings.social.backend)  # an unknown social.backend lists the available backends
    if "cbf" in settings.guards.stages:
        from guards.cbf.backends import make_backend

        make_backend(settings.cbf.solver)  # an unknown name names cbf.solver and lists the available
