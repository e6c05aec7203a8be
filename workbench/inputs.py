"""Reading a user's files safely: one TOML reader with stated limits, and names that become paths.

Every TOML file the workbench reads (scenarios and what they extend, matrix
files, prototype, model and trajectory files) goes through :func:`read_toml`,
which refuses, in one line naming the file, what cannot be read as a small
TOML document:

* a path that does not exist ("not found"), a folder or a device;
* a file larger than :data:`MAX_TOML_BYTES`;
* bytes that are not UTF-8 text;
* invalid TOML;
* arrays or tables nested more than :data:`MAX_NESTING` levels deep.

:func:`check_name` refuses names that would not stay one folder name when the
workbench writes outputs under them (a scenario's or a matrix's ``name``).
"""

from __future__ import annotations

import os
import stat
import tomllib
import unicodedata
from pathlib import Path
from typing import Any, Callable

__all__ = ["MAX_TOML_BYTES", "MAX_NESTING", "MAX_NAME_LENGTH", "MAX_LABEL_LENGTH", "read_toml", "nesting_depth",
           "check_name", "check_label", "a_value", "resolve_path"]

#: Largest TOML file the workbench reads, bytes (the paper's matrix is about 2 kB, a model file 20 kB).
MAX_TOML_BYTES = 4 * 1024 * 1024

#: Deepest nesting of arrays and tables a TOML file may have (the workbench's formats use at most 4).
MAX_NESTING = 32

#: Longest name that becomes a folder name (most file systems allow 255 bytes).
MAX_NAME_LENGTH = 100

#: Longest label (an SSD's name) the workbench accepts, characters.
MAX_LABEL_LENGTH = 1000

#: ``fail(path, key, expected)`` returns the exception to raise.
Fail = Callable[[Path, "str | None", str], Exception]


def nesting_depth(value: Any, limit: int = MAX_NESTING) -> int:
    """Depth of nested lists and tables in a parsed TOML value (a scalar is 0), counted up to ``limit + 1``."""
    depth = 0
    level = [value]
    while depth <= limit:
        containers = [v for v in level if isinstance(v, (dict, list))]
        if not containers:
            break
        depth += 1
        level = [x for c in containers for x in (c.values() if isinstance(c, dict) else c)]
    return depth


def _scan_depth(text: str, limit: int) -> bool:
    """True when brackets outside strings and comments nest deeper than ``limit`` (a cheap pre-check).

    It makes sure a hostile file is refused with the limit, not with the
    parser's own recursion error; strings and comments are skipped so that
    brackets inside them do not count.
    """
    depth = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif c in "\"'":
            triple = text.startswith(c * 3, i)
            quote = c * 3 if triple else c
            j = i + len(quote)
            while j < n:
                if c == '"' and text[j] == "\\":
                    j += 2
                    continue
                if text.startswith(quote, j):
                    break
                if not triple and text[j] == "\n":
                    break
                j += 1
            i = j + len(quote)
            continue
        elif c in "[{":
            depth += 1
            if depth > limit:
                return True
        elif c in "]}":
            depth = max(0, depth - 1)
        i += 1
    return False


def _dotted_depth(text: str) -> int:
    """The most dotted parts of a table header or key in ``text`` (a cheap pre-check, linear in its length).

    tomllib takes time quadratic in the parts of one dotted key (a header of
    200 000 parts does not finish); dots inside a quoted key count too, which
    only makes the check stricter.
    """
    most = 0
    for line in text.splitlines():
        s = line.lstrip()
        if not s or s[0] == "#":
            continue
        if s[0] == "[":
            end = s.find("]", 1 if not s.startswith("[[") else 2)
            key = s[:end] if end >= 0 else s
        else:
            eq = s.find("=")
            if eq < 0:
                continue
            key = s[:eq]
        most = max(most, key.count(".") + 1)
    return most


def read_toml(path: str | os.PathLike, what: str, fail: Fail, *, referrer: Path | None = None,
              key: str | None = None, hint: str | None = None) -> dict:
    """Read a TOML file within the limits of this module.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file is meant to be ("scenario file", "prototype file", ...),
        for the messages.
    fail : callable
        ``fail(path, key, expected)`` returns the workbench exception to raise;
        ``path`` is the file in error (``referrer`` for a missing file it names).
    referrer : Path, optional
        The file that names ``path`` (an ``extends``), and ``key`` the key
        that names it: a missing file is reported there.
    hint : str, optional
        What may be given instead, added to "not found" ("1, 2, 3 or the path of a .toml file").

    Returns
    -------
    dict
        The parsed document.
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        more = f"; expected {hint}" if hint else ""
        if referrer is not None:
            raise fail(referrer, key, f"{what} {p} not found{more}") from None
        raise fail(p, None, f"{what} not found{more}") from None
    except OSError as exc:
        raise fail(p, None, f"cannot be read ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise fail(p, None, f"is a folder, expected a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise fail(p, None, f"is not a regular file, expected a {what}")
    if st.st_size > MAX_TOML_BYTES:
        raise fail(p, None, f"{st.st_size} bytes, more than the {MAX_TOML_BYTES} bytes a {what} may have")
    try:
        with open(p, "rb") as fh:
            raw = fh.read(MAX_TOML_BYTES + 1)
    except OSError as exc:
        raise fail(p, None, f"cannot be read ({exc.strerror})") from None
    if len(raw) > MAX_TOML_BYTES:
        raise fail(p, None, f"more than the {MAX_TOML_BYTES} bytes a {what} may have")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise fail(p, None, f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); "
                            f"expected a {what} in TOML") from None
    text = text.removeprefix("\ufeff")
    if _dotted_depth(text) > MAX_NESTING:
        raise fail(p, None, f"keys of more than {MAX_NESTING} dotted parts (tables nested more than "
                            f"{MAX_NESTING} levels deep)")
    if _scan_depth(text, MAX_NESTING):
        raise fail(p, None, f"arrays or tables nested more than {MAX_NESTING} levels deep")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise fail(p, None, f"not valid TOML ({exc})") from None
    except RecursionError:
        raise fail(p, None, f"arrays or tables nested more than {MAX_NESTING} levels deep") from None
    if nesting_depth(data) > MAX_NESTING:
        raise fail(p, None, f"arrays or tables nested more than {MAX_NESTING} levels deep")
    return data


def _invisible(c: str) -> bool:
    """A control, format, surrogate, private or unassigned character, or a line or paragraph separator."""
    return unicodedata.category(c) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp")


def check_label(name: Any, limit: int = MAX_LABEL_LENGTH) -> str | None:
    """Why ``name`` cannot be shown as a label (a name that is never a path by itself), or None when it can.

    A label is a non-empty string of at most ``limit`` characters without
    control or format characters (C0 and C1 controls, zero-width and
    direction marks, U+2028 and U+2029), which would change what a terminal
    or a page shows.
    """
    if not isinstance(name, str) or not name.strip():
        return "a non-empty string"
    if len(name) > limit:
        return f"a name of at most {limit} characters, got {len(name)}"
    bad = [c for c in name if _invisible(c)]
    if bad:
        codes = ", ".join(dict.fromkeys(f"U+{ord(c):04X}" for c in bad))
        return f"a name without control or format characters, got {codes}"
    return None


def check_name(name: Any) -> str | None:
    """Why ``name`` cannot be used as one folder name, or None when it can.

    A name must be a non-empty string of at most :data:`MAX_NAME_LENGTH`
    characters, without control or format characters (:func:`check_label`),
    without ``/`` or ``\\``, and neither ``.`` nor ``..``.
    """
    problem = check_label(name, MAX_NAME_LENGTH)
    if problem:
        return problem
    if "/" in name or "\\" in name:
        return f"a name without '/' or '\\' (it names an output folder), got {name!r}"
    if name.strip() in (".", ".."):
        return f"a name other than '.' or '..' (it names an output folder), got {name!r}"
    return None


def resolve_path(path: str | os.PathLike, fail: Fail, *, referrer: Path | None = None, key: str | None = None,
                 what: str = "file") -> Path:
    """``Path(path).expanduser().resolve()``, with a path the system cannot resolve refused in one line.

    Refused: a NUL character, ``~user`` of a user that does not exist, a
    symbolic link loop and a path too long. ``referrer`` and ``key`` name where
    the path was given.
    """
    where = referrer if referrer is not None else Path(str(path).replace("\0", "\\0"))
    text = os.fspath(path)
    if "\0" in str(text):
        raise fail(where, key, f"a {what} path without NUL characters, got {str(text)!r}")
    p = Path(text)
    if str(text).startswith("~"):
        try:
            expanded = p.expanduser()
        except RuntimeError:  # "Could not determine home directory"
            expanded = p
        if str(expanded).startswith("~"):
            raise fail(where, key, f"a {what} path; {str(text).split('/')[0]} names no user of this system")
        p = expanded
    try:
        return p.resolve()
    except RuntimeError:  # Python 3.11: "Symlink loop from ..."
        raise fail(where, key, f"a {what} path without a symbolic link loop, got {text}") from None
    except OSError as exc:
        raise fail(where, key, f"a {what} path that resolves ({exc.strerror}), got {text}") from None


_TOML_KINDS = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "an array",
               dict: "a table"}


def a_value(value: Any) -> str:
    """What a parsed TOML value is, in English with its article ("an array", "a table", "an integer")."""
    for t, words in _TOML_KINDS.items():
        if type(value) is t:
            return words
    name = type(value).__name__
    return ("an " if name[:1].lower() in "aeiou" else "a ") + name
