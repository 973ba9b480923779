"""MAVLink 2 signing keys: generate, write and read key files.

Key file format: one line of 64 hexadecimal characters (the 32-byte secret key), written
with owner-only permissions (0600). Reading also accepts a file of exactly 32 raw bytes
(what some ground stations store). A key file that group or others may read, or that
another user owns, is refused: a leaked key lets anyone command the vehicles.

The same file serves the simulated autopilot (``swarmsearch sitl --signing-key FILE``) and
the pymavlink agent backend (``mav.setup_signing(key, ...)``). MAVSDK cannot sign.
"""

from __future__ import annotations

import os
import secrets
import stat
import string
from pathlib import Path

KEY_LEN = 32
KEY_HEX_LEN = 2 * KEY_LEN
KEY_FILE_MODE = 0o600


class SigningKeyError(ValueError):
    """A key file that is missing, malformed or not private; the message names the file."""


def generate_key() -> bytes:
    """A fresh 32-byte key from the operating system's cryptographic random source."""
    return secrets.token_bytes(KEY_LEN)


def key_to_text(key: bytes) -> str:
    """The key file's content for ``key``: 64 lowercase hex characters and a newline."""
    _check_length(key, "key")
    return key.hex() + "\n"


def write_key_file(path: str | os.PathLike[str], key: bytes, *, overwrite: bool = False) -> Path:
    """Write ``key`` to ``path`` with mode 0600, never readable by others even briefly.

    Without ``overwrite`` an existing file is an error (a key in use must not be replaced by
    accident). With it, the new key goes to a private temporary file renamed over the old one.
    """
    _check_length(key, "key")
    target = Path(path)
    if target.exists() and not overwrite:
        raise SigningKeyError(f"signing key file {target} already exists (use --force to replace it)")
    if not target.parent.is_dir():
        raise SigningKeyError(f"signing key file {target}: directory {target.parent} does not exist")
    temp = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")
    fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, KEY_FILE_MODE)
    try:
        with os.fdopen(fd, "w", encoding="ascii") as handle:
            handle.write(key_to_text(key))
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temp, KEY_FILE_MODE)  # umask cannot widen it, but a pre-set ACL default might
        os.replace(temp, target)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    return target


def read_key_file(path: str | os.PathLike[str], *, check_permissions: bool = True) -> bytes:
    """The 32-byte key in ``path`` (64 hex characters, or 32 raw bytes).

    Raises :class:`SigningKeyError` if the file is missing, not a regular file, readable or
    writable by group or others, owned by another user, or not a key.
    """
    source = Path(path)
    try:
        info = source.stat()
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file {source} does not exist "
                              f"(create one with: swarmsearch keygen --out {source})") from None
    except OSError as exc:
        raise SigningKeyError(f"signing key file {source}: {exc.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise SigningKeyError(f"signing key file {source} is not a regular file")
    if check_permissions:
        _check_private(source, info)
    data = source.read_bytes()
    return parse_key(data, str(source))


def parse_key(data: bytes, source: str = "key") -> bytes:
    """Decode key file content: 64 hex characters (surrounding whitespace allowed) or 32 raw bytes."""
    text = data.strip()
    if len(text) == KEY_HEX_LEN and all(chr(c) in string.hexdigits for c in text):
        return bytes.fromhex(text.decode("ascii"))
    if len(data) == KEY_LEN:
        return bytes(data)
    raise SigningKeyError(f"signing key file {source}: expected {KEY_HEX_LEN} hex characters or "
                          f"{KEY_LEN} raw bytes, found {len(data)} bytes that are neither")


def _check_private(source: Path, info: os.stat_result) -> None:
    mode = stat.S_IMODE(info.st_mode)
    if mode & 0o077:
        raise SigningKeyError(f"signing key file {source} has mode {mode:04o}, open to group or others; "
                              f"run: chmod 600 {source}")
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        raise SigningKeyError(f"signing key file {source} belongs to user id {info.st_uid}, not to "
                              f"this user ({os.getuid()})")


def _check_length(key: bytes, what: str) -> None:
    if not isinstance(key, bytes | bytearray) or len(key) != KEY_LEN:
        size = len(key) if isinstance(key, bytes | bytearray) else type(key).__name__
        raise SigningKeyError(f"signing {what} must be {KEY_LEN} bytes, got {size}")
