"""The secret key of a keyed audit log: from a key file or the ``G2NAV_AUDIT_KEY`` environment variable.

The key is the file's bytes with surrounding whitespace (a final newline) removed,
or the variable's value encoded as UTF-8. It is never written to the log or the
anchor: records carry only :func:`~guards.audit.records.key_id`, a tag that names
the key. Whoever holds the key can rewrite a keyed log, so keep it off the robot's
writable storage where possible (e.g. a file readable only by the service's user).

A key file must be a regular file that only its owner can read or write (mode 0600
or 0400, as ``ssh`` asks of a private key), at most :data:`MAX_KEY_BYTES` long, and
hold at least :data:`MIN_KEY_BYTES` bytes (e.g. ``head -c 32 /dev/urandom | base64 > K``).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Mapping

from g2nav_safe.errors import ConfigError

__all__ = ["AUDIT_KEY_ENV", "MAX_KEY_BYTES", "MIN_KEY_BYTES", "load_key", "read_key_file"]

#: the environment variable holding the key when no key file is given
AUDIT_KEY_ENV = "G2NAV_AUDIT_KEY"
#: the shortest key accepted [bytes]
MIN_KEY_BYTES = 16
#: the longest key file read [bytes]
MAX_KEY_BYTES = 4096


def _check_key(key: bytes, field: str, where: str) -> bytes:
    key = key.strip()
    if not key:
        raise ConfigError(field, where, f"a key of at least {MIN_KEY_BYTES} bytes (it is empty)")
    if len(key) < MIN_KEY_BYTES:
        raise ConfigError(field, where, f"a key of at least {MIN_KEY_BYTES} bytes (it has {len(key)})")
    return key


def read_key_file(path: str | os.PathLike[str], field: str = "--audit-key-file") -> bytes:
    """The key in the file at ``path``.

    Raises:
        ConfigError: naming ``field`` and the path: missing, not a regular file, readable
            or writable by group or others, too long, empty or too short.
    """
    where = os.fspath(path)
    try:
        fd = os.open(where, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ConfigError(field, where, "an existing key file (no such file)") from None
    except OSError as exc:
        raise ConfigError(field, where, f"a readable key file ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(field, where, "a regular key file (it is not a regular file)")
        mode = stat.S_IMODE(st.st_mode)
        if mode & 0o077:
            raise ConfigError(field, where, f"a key file only its owner can access (mode {mode:04o}; "
                                            f"run: chmod 600 {where})")
        if st.st_size > MAX_KEY_BYTES:
            raise ConfigError(field, where, f"a key file of at most {MAX_KEY_BYTES} bytes "
                                            f"(it has {st.st_size})")
        data = os.read(fd, MAX_KEY_BYTES + 1)
    except OSError as exc:
        raise ConfigError(field, where, f"a readable key file ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    return _check_key(data, field, where)


def load_key(key_file: str | os.PathLike[str] | None = None, *, env: Mapping[str, str] | None = None,
             field: str = "--audit-key-file") -> bytes | None:
    """The audit key: from ``key_file`` if given, else from ``$G2NAV_AUDIT_KEY`` if set, else ``None``.

    Args:
        key_file: path of the key file (``None`` or ``""``: none).
        env: the environment (default ``os.environ``).
        field: the option or parameter named in errors.

    Raises:
        ConfigError: a bad key file (see :func:`read_key_file`), or the variable set
            but empty or shorter than :data:`MIN_KEY_BYTES`.
    """
    if key_file:
        return read_key_file(key_file, field)
    value = (os.environ if env is None else env).get(AUDIT_KEY_ENV)
    if value is None:
        return None
    return _check_key(value.encode("utf-8", "surrogateescape"), AUDIT_KEY_ENV, "<its value, not shown>")
