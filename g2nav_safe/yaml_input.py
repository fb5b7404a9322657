"""Reading settings and scenario YAML files strictly: the limits every file must keep.

:func:`read_yaml_file` is the one way the project reads a YAML file (``--config``,
``--scenario-file``, the ROS node's parameters file). It refuses, with a one-line
:class:`~g2nav_safe.errors.ConfigError` naming the file and, for YAML errors, the line
and column:

- a file larger than :data:`MAX_FILE_BYTES`, or one that is not UTF-8 text (binary
  data, NUL bytes, another encoding);
- YAML anchors and aliases (``&a`` / ``*a``): a few lines of aliases expand to
  billions of nodes (an "alias bomb"), and no settings or scenario file needs them;
- a mapping with the same key twice (YAML says keys are unique; PyYAML silently keeps
  the last one, so a typo'd copy would override the intended value);
- nesting deeper than :data:`MAX_DEPTH` lists or mappings;
- an integer literal with more than :data:`MAX_INT_DIGITS` digits (no setting needs one,
  and a 400-digit integer overflows a float).

Everything else is PyYAML's safe loader (no Python objects are ever constructed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from g2nav_safe.errors import ConfigError

__all__ = ["MAX_DEPTH", "MAX_FILE_BYTES", "MAX_INT_DIGITS", "read_yaml_file", "strict_load"]

#: the largest YAML file read (1 MiB: the largest scenario file of the project is a few kB)
MAX_FILE_BYTES = 1 << 20
#: the deepest nesting of lists and mappings accepted (a scenario file needs 4)
MAX_DEPTH = 32
#: the most digits an integer literal may have
MAX_INT_DIGITS = 18


class _Refused(yaml.MarkedYAMLError):
    """A document the strict loader refuses (with where it is)."""


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader without anchors/aliases or duplicate keys, with bounded nesting and integers."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            raise _Refused(None, None, f"an alias (*{event.anchor}): aliases and anchors are not allowed",
                           event.start_mark)
        if getattr(event, "anchor", None) is not None:
            raise _Refused(None, None, f"an anchor (&{event.anchor}): aliases and anchors are not allowed",
                           event.start_mark)
        nests = isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent))
        if nests:
            self._depth += 1
            if self._depth > MAX_DEPTH:
                raise _Refused(None, None, f"lists or mappings nested more than {MAX_DEPTH} deep",
                               event.start_mark)
        try:
            return super().compose_node(parent, index)
        finally:
            if nests:
                self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable: the base class reports it
                    continue
                if first is not None:
                    raise _Refused(None, None, f"the key {key!r} a second time (first at line {first.line + 1})",
                                   key_node.start_mark)
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep)

    def construct_yaml_int(self, node: Any) -> Any:
        digits = sum(c.isdigit() for c in str(node.value))
        if digits > MAX_INT_DIGITS:
            raise _Refused(None, None, f"an integer of {digits} digits (at most {MAX_INT_DIGITS})",
                           node.start_mark)
        return super().construct_yaml_int(node)


_StrictLoader.add_constructor("tag:yaml.org,2002:int", _StrictLoader.construct_yaml_int)
_StrictLoader.add_constructor("tag:yaml.org,2002:map", _StrictLoader.construct_yaml_map)


def _where(exc: yaml.YAMLError) -> str:
    """One line: what is wrong, at line L, column C."""
    if isinstance(exc, yaml.MarkedYAMLError):
        parts = [p for p in (exc.context, exc.problem) if p]
        what = "; ".join(" ".join(str(p).split()) for p in parts) or "a YAML error"
        mark = exc.problem_mark or exc.context_mark
        if mark is not None:
            what += f" at line {mark.line + 1}, column {mark.column + 1}"
        return what
    if isinstance(exc, yaml.reader.ReaderError):
        return f"no special character (found #x{exc.character:04x} at offset {exc.position})"
    return " ".join(str(exc).split())


def strict_load(text: str) -> Any:
    """Parse one YAML document with the strict loader; raises ``yaml.YAMLError`` (see the module docstring)."""
    loader = _StrictLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def read_yaml_file(path: str | Path, field: str) -> Any:
    """The parsed contents of a YAML file; :class:`ConfigError` (``field``, the file) for anything refused."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(field, str(p), f"a readable YAML file ({exc.strerror or exc})") from exc
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(field, str(p), f"a YAML file of at most {MAX_FILE_BYTES} bytes")
    if b"\x00" in data:
        raise ConfigError(field, str(p), f"a UTF-8 text file (NUL byte at offset {data.index(0)}: binary data)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(field, str(p), f"a UTF-8 text file (byte 0x{data[exc.start]:02x} at offset "
                                         f"{exc.start} is not UTF-8)") from None
    try:
        return strict_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(field, str(p), f"valid YAML ({_where(exc)})") from None
    except RecursionError:  # the parser's own recursion on some inputs; nesting is bounded above
        raise ConfigError(field, str(p), "valid YAML (nested too deeply)") from None
