"""Guard stages between the planner and Pure Pursuit, the guard chain, and audit records.

Each guard is pure (no I/O, no clock reads) and never raises for bad input: it
STOPs with its own reason. :func:`make_chain` builds the chain the stack runs
from ``settings.guards.stages``; the registry (:mod:`guards.registry`) owns the
stage names and the order rule (``cbf`` last), and :func:`guard_stages` turns a
spec such as ``"reflex+cbf"`` into stages.
"""

from guards.audit import (
                          AuditLog,
                          AuditSummary,
                          MemoryAuditSink,
                          VerifyReport,
                          format_summary,
                          make_record,
                          summarise_log,
                          verify_log,
)
from guards.base import Action, CostInjection, Guard, GuardInput, GuardResult, Reason
from guards.chain import ChainResult, GuardChain, limit_command
from guards.input_check import InputCheckGuard
from guards.reflex_zone import ReflexZoneGuard, near_field_mask, reflex_zone_mask
from guards.registry import (
                          GuardNotAvailable,
                          GuardNotFound,
                          StageOrderError,
                          available_guards,
                          check_stages,
                          guard_stages,
                          make_chain,
                          make_guard,
)

__all__ = [
                          "Action",
                          "AuditLog",
                          "AuditSummary",
                          "ChainResult",
                          "CostInjection",
                          "Guard",
                          "GuardChain",
                          "GuardInput",
                          "GuardNotAvailable",
                          "GuardNotFound",
                          "GuardResult",
                          "InputCheckGuard",
                          "MemoryAuditSink",
                          "Reason",
                          "ReflexZoneGuard",
                          "StageOrderError",
                          "VerifyReport",
                          "available_guards",
                          "check_stages",
                          "format_summary",
                          "guard_stages",
                          "limit_command",
                          "make_chain",
                          "make_guard",
                          "make_record",
                          "near_field_mask",
                          "reflex_zone_mask",
                          "summarise_log",
                          "verify_log",
]
