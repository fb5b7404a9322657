"""Guard stages between the planner and Pure Pursuit, the guard chain, and audit records.

Each guard is pure (no I/O, no clock reads) and never raises for bad input: it
STOPs with its own reason. :func:`make_chain` builds the chain the stack runs
from ``settings.guards.stages``.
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
from guards.registry import GuardNotAvailable, GuardNotFound, available_guards, make_chain, make_guard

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
                          "VerifyReport",
                          "available_guards",
                          "format_summary",
                          "limit_command",
                          "make_chain",
                          "make_guard",
                          "make_record",
                          "near_field_mask",
                          "reflex_zone_mask",
                          "summarise_log",
                          "verify_log",
]
