"""Audit records: hash-chained JSON lines, their log, verification and summary.

- :mod:`guards.audit.records`: the record schema, JSON-safe values, canonical
  JSON, hashes, unsealed records (:func:`make_record`) and their sealing;
- :mod:`guards.audit.sinks`: :class:`AuditLog` (the file) and :class:`MemoryAuditSink`;
- :mod:`guards.audit.verify`: :func:`verify_log` / :func:`verify_lines` and
  :func:`check_audit_file`;
- :mod:`guards.audit.summary`: :func:`summarise_log`, :func:`summarise_records`
  and :func:`format_summary`.

The names below are re-exported so that ``from guards.audit import ...`` keeps working.
"""

from guards.audit.records import (
    NOT_GUARDS,
    SCHEMA,
    ZERO_HASH,
    canonical_json,
    json_safe,
    make_record,
    pipeline_record,
    record_hash,
)
from guards.audit.sinks import AuditLog, MemoryAuditSink
from guards.audit.summary import AuditSummary, Intervention, format_summary, summarise_log, summarise_records
from guards.audit.verify import VerifyReport, check_audit_file, verify_lines, verify_log

__all__ = [
    "NOT_GUARDS",
    "SCHEMA",
    "ZERO_HASH",
    "AuditLog",
    "AuditSummary",
    "Intervention",
    "MemoryAuditSink",
    "VerifyReport",
    "canonical_json",
    "check_audit_file",
    "format_summary",
    "json_safe",
    "make_record",
    "pipeline_record",
    "record_hash",
    "summarise_log",
    "summarise_records",
    "verify_lines",
    "verify_log",
]
