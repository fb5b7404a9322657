"""Audit records: hash-chained JSON lines, their log, verification and summary.

- :mod:`guards.audit.records`: the record schema, JSON-safe values, canonical
  JSON, hashes, unsealed records (:func:`make_record`) and their sealing;
- :mod:`guards.audit.keys`: the secret key of a keyed log (:func:`load_key`: a key file
  or ``$G2NAV_AUDIT_KEY``);
- :mod:`guards.audit.anchor`: the anchor file (record count and last hash beside the log);
- :mod:`guards.audit.sinks`: :class:`AuditLog` (the file, its anchor and bounded write queue),
  :func:`open_audit_log` (a log from a path and a key file) and :class:`MemoryAuditSink`;
- :mod:`guards.audit.verify`: :func:`verify_log` / :func:`verify_lines` and
  :func:`check_audit_file`;
- :mod:`guards.audit.summary`: :func:`summarise_log`, :func:`summarise_records`
  and :func:`format_summary`.

The names below are re-exported so that ``from guards.audit import ...`` keeps working.
"""

from guards.audit.anchor import Anchor, anchor_path, read_anchor
from guards.audit.keys import AUDIT_KEY_ENV, load_key
from guards.audit.records import (
    NOT_GUARDS,
    SCHEMA,
    ZERO_HASH,
    canonical_json,
    json_safe,
    key_id,
    make_record,
    pipeline_record,
    record_hash,
)
from guards.audit.sinks import AUDIT_QUEUE_LIMIT, AuditLog, AuditQueue, MemoryAuditSink, open_audit_log
from guards.audit.summary import AuditSummary, Intervention, format_summary, summarise_log, summarise_records
from guards.audit.verify import VerifyReport, check_audit_file, verify_lines, verify_log

__all__ = [
    "AUDIT_KEY_ENV",
    "AUDIT_QUEUE_LIMIT",
    "NOT_GUARDS",
    "SCHEMA",
    "ZERO_HASH",
    "Anchor",
    "AuditLog",
    "AuditQueue",
    "AuditSummary",
    "Intervention",
    "MemoryAuditSink",
    "VerifyReport",
    "anchor_path",
    "canonical_json",
    "check_audit_file",
    "format_summary",
    "json_safe",
    "key_id",
    "load_key",
    "make_record",
    "open_audit_log",
    "pipeline_record",
    "read_anchor",
    "record_hash",
    "summarise_log",
    "summarise_records",
    "verify_lines",
    "verify_log",
]
