"""Reading input files and writing outputs, for every layer: size-checked UTF-8 JSON input with
``FormatError`` messages that name the file and the problem, and atomic writes (a temporary
sibling and a rename, so readers never see half a file).

Input files must be regular files no larger than ``max_file_bytes()`` (checked before they are
read), UTF-8 JSON without NaN, infinities, duplicate keys or integers of more than
``MAX_INT_DIGITS`` digits; ``RECONFIG_MAX_FILE_BYTES`` raises the size limit (docs/format.md "Limits").
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Any


class FormatError(ValueError):
    """An input (task, plan, suite or other file) that is not well formed; the message names the file and field."""


#: Default largest input file in bytes (``RECONFIG_MAX_FILE_BYTES`` overrides it).
MAX_FILE_BYTES = 32 * 2**20
#: Integers in input files have at most this many digits (an int64 has 19).
MAX_INT_DIGITS = 20


def env_limit(name: str, default: int) -> int:
    text = os.environ.get(name)
    if text is None:
        return default
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise FormatError(f"environment variable {name}: expected a positive integer, got {text!r}")
    return value


def max_file_bytes() -> int:
    """Largest input file read, in bytes: ``RECONFIG_MAX_FILE_BYTES`` or ``MAX_FILE_BYTES``."""
    return env_limit("RECONFIG_MAX_FILE_BYTES", MAX_FILE_BYTES)


def short_json(value) -> str:
    """JSON text of a value for a message, cut to 60 characters."""
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_input_file(path: str | os.PathLike) -> None:
    """FormatError unless ``path`` is a regular file (not a FIFO, device or folder, which could
    block or never end) of at most ``max_file_bytes()``; checked without opening it."""
    path = Path(path)
    limit = max_file_bytes()
    try:
        info = os.stat(path)
    except OSError as err:
        raise FormatError(f"{path}: cannot read: {err.strerror}") from None
    if stat.S_ISDIR(info.st_mode):
        raise FormatError(f"{path}: is a folder, not a file")
    if not stat.S_ISREG(info.st_mode):
        raise FormatError(f"{path}: not a regular file (a pipe, socket or device); give a file")
    if info.st_size > limit:
        raise FormatError(f"{path}: {info.st_size} bytes, more than the input limit of {limit} "
                          "(set RECONFIG_MAX_FILE_BYTES to raise it)")


def read_input(path: str | os.PathLike) -> bytes:
    """The bytes of an input file that passes ``check_input_file``."""
    path = Path(path)
    limit = max_file_bytes()
    check_input_file(path)
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except OSError as err:
        raise FormatError(f"{path}: cannot read: {err.strerror}") from None
    if len(data) > limit:
        raise FormatError(f"{path}: more than the input limit of {limit} bytes (set RECONFIG_MAX_FILE_BYTES to raise it)")
    return data


def _decode_text(path: Path, data: bytes) -> str:
    if data[:2] in (b"\xff\xfe", b"\xfe\xff") or (len(data) > 1 and (data[0] == 0 or data[1] == 0)):
        raise FormatError(f"{path}: not UTF-8 text (it looks like UTF-16 or UTF-32): save it as UTF-8")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise FormatError(f"{path}: not UTF-8 text: byte 0x{data[err.start]:02x} at offset {err.start} "
                          f"(line {line}) is not valid UTF-8") from None


def _json_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise FormatError(f"an integer of {digits} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _json_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise FormatError(f"the number {text[:30]} is out of range")
    return value


def _json_constant(text: str):
    raise FormatError(f"{text} is not a JSON number")


def _json_object(pairs: list) -> dict:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen = set()
        for key, _ in pairs:
            if key in seen:
                raise FormatError(f"duplicate key {short_json(key)} in an object")
            seen.add(key)
    return out


def read_json(path: str | os.PathLike) -> Any:
    """Decode a JSON file (``read_input``, UTF-8); FormatError names the file and the place of
    a syntax error, or what is out of range (NaN, infinities, huge integers, duplicate keys)."""
    path = Path(path)
    text = _decode_text(path, read_input(path))
    try:
        return json.loads(text, parse_int=_json_int, parse_float=_json_float, parse_constant=_json_constant,
                          object_pairs_hook=_json_object)
    except json.JSONDecodeError as err:
        raise FormatError(f"{path}: not valid JSON: {err.msg} at line {err.lineno} column {err.colno}") from None
    except FormatError as err:
        raise FormatError(f"{path}: not valid JSON: {err}") from None
    except RecursionError:
        raise FormatError(f"{path}: not valid JSON: nested too deeply") from None


def check_output(path: str | os.PathLike) -> Path:
    """``path`` as a place to write a new file: FormatError when it is a symbolic link or an
    existing non-regular file (a folder, pipe or device), which a rename would silently replace."""
    path = Path(path)
    if path.is_symlink():
        raise FormatError(f"{path}: is a symbolic link; refusing to replace it (write to its target instead)")
    if path.exists() and not path.is_file():
        raise FormatError(f"{path}: exists and is not a regular file; refusing to replace it")
    return path


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two paths name the same file (also through links); False if either is missing."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def temporary_sibling(path: Path, suffix: str = ".tmp") -> Path:
    """A new empty file with a unique hidden name next to ``path``, for writing then renaming."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    os.chmod(tmp, 0o644)
    return Path(tmp)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write a file through a uniquely named temporary file in its folder and a rename, so
    readers never see half a file and a crash leaves the old file whole (``check_output``
    refuses symbolic links and non-regular files)."""
    path = check_output(path)
    tmp = temporary_sibling(path)
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json_atomic(path: str | os.PathLike, data: Any) -> None:
    """Write JSON atomically (``write_bytes_atomic``)."""
    write_bytes_atomic(path, (json.dumps(data, indent=1) + "\n").encode())
