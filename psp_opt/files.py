"""Strict reading and atomic writing of psp-opt's files: the one place outputs are written.

**The output-path rule** (checked by :func:`check_output` before any work starts):

- an output path is a non-empty file name; it may not be an existing folder, end with a
  path separator, or lie below an existing file;
- missing parent folders are created (like ``mkdir -p``) when the file is written; the
  nearest existing ancestor must be a folder we may write into;
- an existing file at the path is replaced, but only if it is writable;
- figures must name a format matplotlib writes (``.png``, ``.pdf``, ``.svg``, ...), by suffix;
- two outputs of one command may not be the same file.

A violation is an :class:`~psp_opt.errors.OutputError` (one line, exit code 2).

**Atomic writes.** Every output goes through :func:`atomic_path`: the writer writes a
temporary file in the destination's folder (same suffix, so format detection by name still
works), which then replaces the destination with ``os.replace``. A failed or interrupted
write (a full disk, an exception in the writer) leaves the old file untouched and removes
the temporary one; two processes writing the same output leave the last complete file.

**Strict reading.** :func:`read_text` refuses missing files, folders, files above
:data:`MAX_INPUT_BYTES`, and anything that is not UTF-8 text (binary data, NUL bytes);
:func:`read_document` parses TOML (``.toml``) or JSON (anything else) and refuses JSON's
non-standard ``NaN`` / ``Infinity`` literals. :func:`json_bytes` writes non-finite numbers
as ``null``, so no output JSON ever holds a bare ``NaN``.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from pathlib import Path

from psp_opt.errors import FileFormatError, OutputError

MAX_INPUT_BYTES = 256 * 1024 * 1024
"""Largest input text file read (bytes): 256 MiB (a 25-step plan is about 1 MiB)."""

FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg", ".eps", ".ps", ".tif")
"""Figure suffixes accepted for plots (formats of matplotlib's Agg backend)."""


def _one_line(text: str, limit: int = 300) -> str:
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def check_output(path, what: str = "output", *, figure: bool = False) -> Path:
    """Check ``path`` against the output-path rule of the module docstring; return it.

    Args:
        path: the output path (str or PathLike).
        what: how to name it in messages (e.g. ``"--out"``).
        figure: the file is a matplotlib figure (its suffix must name a format).

    Raises:
        OutputError: the path breaks the rule.
    """
    text = os.fspath(path) if path is not None else ""
    if not isinstance(text, str) or not text.strip():
        raise OutputError(f"{what}: empty output path")
    if "\0" in text:
        raise OutputError(f"{what}: the path holds a NUL character")
    if text.endswith(("/", os.sep)):
        raise OutputError(f"{what} {text!r} names a folder, not a file")
    p = Path(text)
    if p.is_dir():
        raise OutputError(f"{what} {text!r} is an existing folder, not a file")
    if figure and p.suffix.lower() not in FIGURE_SUFFIXES:
        raise OutputError(
            f"{what} {text!r}: a figure needs one of the suffixes {', '.join(FIGURE_SUFFIXES)}"
        )
    if p.exists() or p.is_symlink():
        if not p.is_file():
            raise OutputError(f"{what} {text!r} exists and is not a regular file")
        if not os.access(p, os.W_OK):
            raise OutputError(f"{what} {text!r} exists and is read-only")
    parent = p.absolute().parent
    while not parent.exists():
        if parent.parent == parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{what} {text!r}: {str(parent)!r} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {text!r}: the folder {str(parent)!r} is not writable")
    return p


def check_output_dir(path, what: str = "output folder", names=()) -> Path:
    """Check an output folder before any work: an existing folder we may write into, or a
    path whose missing folders can be created (the rule of the module docstring); each of
    ``names`` (files to be written into it) must pass :func:`check_output`.

    Raises:
        OutputError: the folder cannot be used.
    """
    text = os.fspath(path) if path is not None else ""
    if not isinstance(text, str) or not text.strip():
        raise OutputError(f"{what}: empty path")
    p = Path(text)
    if p.exists() and not p.is_dir():
        raise OutputError(f"{what} {text!r} exists and is not a folder")
    if p.is_dir():
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputError(f"{what} {text!r} is not writable")
    else:
        check_output(p, what)
    for name in names:
        check_output(p / name, f"{what} file")
    return p


def check_outputs(*named) -> list[Path]:
    """:func:`check_output` for ``(what, path, figure)`` triples (``path`` None: skipped),
    and that no two name the same file."""
    seen: dict[Path, str] = {}
    out = []
    for what, path, figure in named:
        if path is None:
            continue
        p = check_output(path, what, figure=figure)
        key = Path(os.path.realpath(p))
        if key in seen:
            raise OutputError(f"{what} and {seen[key]} name the same file {os.fspath(path)!r}")
        seen[key] = what
        out.append(p)
    return out


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """Context manager: a temporary path beside ``path`` to write to; on success it
    replaces ``path`` (``os.replace``), on any exception it is removed and ``path`` is left
    as it was. Missing parent folders are created.

    The temporary file exists (empty, with the usual permissions) when the block starts, has
    ``path``'s suffix and is hidden (``.name.XXXXXXXX.suffix``).

    Raises:
        OutputError: the file could not be written (the OSError's message, one line).
    """
    dest = Path(os.fspath(path))
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        while True:
            tmp = dest.with_name(f".{dest.stem}.{os.urandom(4).hex()}{dest.suffix}")
            try:
                with open(tmp, "xb"):
                    pass
                break
            except FileExistsError:  # pragma: no cover - 32 random bits collided
                continue
    except OSError as exc:
        raise OutputError(f"cannot write {os.fspath(path)!r}: {_one_line(exc)}") from exc
    try:
        yield tmp
        with open(tmp, "rb+") as fh:  # the data reach the disk before the rename
            os.fsync(fh.fileno())
        os.replace(tmp, dest)
    except OSError as exc:
        _remove(tmp)
        raise OutputError(f"cannot write {os.fspath(path)!r}: {_one_line(exc)}") from exc
    except BaseException:
        _remove(tmp)
        raise


def _remove(tmp: Path) -> None:
    with contextlib.suppress(OSError):
        tmp.unlink()


def write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_path`)."""
    return write_bytes(path, text.encode("utf-8"))


def json_bytes(obj, indent: int | None = None) -> bytes:
    """``obj`` as standard JSON, UTF-8 bytes, written by orjson.

    Non-finite numbers (NaN, +-inf) become ``null``; numpy arrays and scalars are written as
    numbers; dict keys that are not strings become strings, as :func:`json.dumps` does. Floats
    are written in their shortest round-trip form, so reading the file back gives the same
    float64 values. A 25-step plan (about 1 MB) is written about ten times faster than by
    :func:`json.dumps` (``bench/bench_cli_startup.py``'s ``psp plan`` case).

    Args:
        obj: dicts, lists, tuples, strings, numbers, booleans, None, numpy arrays.
        indent: None for the compact form; any other value indents by two spaces.

    Raises:
        TypeError: an object that is none of the above (orjson's ``JSONEncodeError``).
    """
    import orjson

    option = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS
    if indent is not None:
        option |= orjson.OPT_INDENT_2
    return orjson.dumps(obj, option=option)


def write_json(path, obj, indent: int | None = None) -> Path:
    """Write ``obj`` as standard JSON (:func:`json_bytes`) to ``path`` atomically."""
    return write_bytes(path, json_bytes(obj, indent))


def read_bytes(path, what: str = "input file", max_bytes: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of a regular file, refusing missing files, folders and huge files.

    Raises:
        FileFormatError: naming ``what`` and the path.
    """
    p = Path(os.fspath(path))
    if not str(path).strip():
        raise FileFormatError(f"{what}: empty file name")
    if p.is_dir():
        raise FileFormatError(f"{what} {str(p)!r} is a folder, not a file")
    if not p.is_file():
        raise FileFormatError(f"{what} {str(p)!r} not found: the file does not exist")
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise FileFormatError(
                f"{what} {str(p)!r} is {size / 2**20:.0f} MiB, above the "
                f"{max_bytes / 2**20:.0f} MiB limit"
            )
        with open(p, "rb") as fh:
            return fh.read(max_bytes + 1)
    except OSError as exc:
        raise FileFormatError(f"cannot read {what} {str(p)!r}: {_one_line(exc)}") from exc


def read_text(path, what: str = "input file", max_bytes: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of a file (:func:`read_bytes`), refusing binary data.

    Raises:
        FileFormatError: missing, a folder, too large, NUL bytes or not UTF-8.
    """
    data = read_bytes(path, what, max_bytes)
    if b"\0" in data:
        raise FileFormatError(f"{what} {os.fspath(path)!r} is binary, not text")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError(
            f"{what} {os.fspath(path)!r} is not UTF-8 text (byte {exc.start})"
        ) from exc


def _no_constant(name: str):
    raise ValueError(f"non-standard JSON number {name}")


def loads_json(text: str, what: str = "input file", path=None):
    """Parse standard JSON (``NaN`` / ``Infinity`` refused); FileFormatError names ``what``."""
    where = f" {os.fspath(path)!r}" if path is not None else ""
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise FileFormatError(
            f"{what}{where} is malformed (not valid JSON): {_one_line(exc)}"
        ) from exc
    except (ValueError, RecursionError) as exc:
        raise FileFormatError(f"{what}{where} is malformed: {_one_line(exc)}") from exc


def read_document(path, what: str = "input file"):
    """A TOML (``.toml`` suffix) or JSON file's content, read with :func:`read_text`.

    Raises:
        FileFormatError: the file cannot be read or parsed (one line naming ``what``).
    """
    if Path(os.fspath(path)).suffix.lower() == ".toml":
        return read_toml(path, what)
    return loads_json(read_text(path, what), what, path)


def read_toml(path, what: str = "config file") -> dict:
    """A TOML file's tables, read with :func:`read_text` (whatever its suffix).

    Raises:
        FileFormatError: the file cannot be read or is not valid TOML (one line).
    """
    import tomllib  # here: a command that reads no TOML file does not import it

    text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FileFormatError(
            f"{what} {os.fspath(path)!r} is malformed (not valid TOML): {_one_line(exc)}"
        ) from exc


INPUT_SUFFIXES = (".toml", ".json")
"""The suffixes of the input files read by :func:`read_input` (terrain, keyframe, robot,
DP-config and campaign files): TOML or JSON, chosen by the suffix."""


def read_input(path, what: str = "input file"):
    """A TOML (``.toml``) or JSON (``.json``) file's content, chosen by its suffix.

    Unlike :func:`read_document`, any other suffix (or none) is an error, not JSON.

    Raises:
        FileFormatError: another suffix, or the file cannot be read or parsed (one line
            naming ``what``).
    """
    suffix = Path(os.fspath(path)).suffix.lower()
    if suffix not in INPUT_SUFFIXES:
        shown = f"suffix {suffix!r}" if suffix else "no suffix"
        raise FileFormatError(
            f"{what} {os.fspath(path)!r} has {shown}: name it .toml (TOML) or .json (JSON)"
        )
    return read_document(path, what)


def check_keys(mapping: dict, known, where: str) -> None:
    """Refuse a key of ``mapping`` not in ``known``: one line naming the key and ``where``
    it is, with the nearest known key as a suggestion (a misspelling, ``apex_heigth``).

    Raises:
        FileFormatError: the first unknown key (in the file's order).
    """
    import difflib

    known = list(known)
    for key in mapping:
        if key in known:
            continue
        near = difflib.get_close_matches(str(key), known, n=1, cutoff=0.6)
        hint = f" (did you mean {near[0]!r}?)" if near else f" (known: {', '.join(known)})"
        raise FileFormatError(f"{where}: unknown key {str(key)!r:.80}{hint}")
