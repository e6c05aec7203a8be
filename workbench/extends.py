"""The one ``extends`` rule: a TOML file read with the chain of files it extends, merged into one table.

Scenario files (:mod:`workbench.cosim.scenario_file`) and the base scenario of a
matrix (:mod:`workbench.batch.matrix`) are both read by :func:`load_extended`,
so a key means the same in both. The rule:

* ``extends = "other.toml"`` names one file, relative to the file that says it;
  that file is read first (with what it extends), then the extending file's
  keys are merged over it.
* Where both files hold a table under the same key, the tables are merged key
  by key, recursively.
* Any other value replaces the extended file's value whole: numbers, strings,
  lists (arrays of tables included: ``[[connections]]`` is replaced, not
  appended), and a table that meets a non-table or the reverse.
* A chain holds at most :data:`MAX_EXTENDS` files; a file that extends itself,
  directly or through others, is refused; ``extends`` must be a non-empty string.

The merged table records which file set each dotted key
(:attr:`Extended.origin`), so that a later check names the file a wrong value
comes from.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

from workbench.inputs import Fail, read_toml

__all__ = ["MAX_EXTENDS", "Extended", "merge_tables", "load_extended"]

#: Longest chain of ``extends`` (a file and the files it extends).
MAX_EXTENDS = 16

#: ``prepare(path, data, depth)``: called on each file's own table before it is merged (depth 0: the file asked for).
Prepare = Callable[[Path, dict, int], None]


@dataclass(frozen=True)
class Extended:
    """A file merged over the chain it extends.

    Attributes
    ----------
    data : dict
        The merged table, without ``extends``.
    files : tuple of Path
        The chain, the most extended file first and the file asked for last.
    origin : Mapping[str, Path]
        Dotted keys, each with the last file that set it or merged into it (a
        table); a key missing here comes from its longest listed prefix.
    """

    data: dict
    files: tuple[Path, ...]
    origin: Mapping[str, Path]


def _merge(base: dict, over: dict, origin: dict[str, Path] | None, source: Path | None, prefix: str) -> dict:
    out = dict(base)
    for k, v in over.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v, origin, source, key + ".")
        else:
            out[k] = v
            if origin is not None:
                for stale in [s for s in origin if s.startswith(key + ".")]:
                    del origin[stale]
        if origin is not None and source is not None:
            origin[key] = source
    return out


def merge_tables(base: dict, over: dict) -> dict:
    """``over`` merged over ``base`` by the rule of this module (neither argument is changed).

    Parameters
    ----------
    base, over : dict
        Parsed TOML tables; ``over`` wins.

    Returns
    -------
    dict
        A new table: nested tables merged key by key, every other value of ``over`` replacing ``base``'s.
    """
    return _merge(base, over, None, None, "")


def load_extended(path: str | Path, *, what: str, fail: Fail, prepare: Prepare | None = None) -> Extended:
    """Read ``path`` and the files it extends, merged by the rule of this module.

    Parameters
    ----------
    path : path-like
        The file asked for.
    what : str
        What the files are ("scenario file"), for the messages of :func:`workbench.inputs.read_toml`.
    fail : callable
        ``fail(path, key, expected)`` returns the exception to raise.
    prepare : callable, optional
        ``prepare(path, data, depth)`` sees each file's own table before the
        merge and may check or annotate it in place (depth 0 is ``path`` itself).

    Returns
    -------
    Extended
        The merged table, the chain of files and which file set each key.

    Raises
    ------
    Exception
        What ``fail`` returns, for a file that cannot be read, an ``extends``
        that is not a path, a cycle or a chain longer than :data:`MAX_EXTENDS`.
    """
    origin: dict[str, Path] = {}
    data, files = _load(Path(path), origin, (), None, what, fail, prepare)
    return Extended(data=data, files=tuple(files), origin=origin)


def _load(path: Path, origin: dict[str, Path], chain: tuple[Path, ...], referrer: Path | None, what: str,
          fail: Fail, prepare: Prepare | None) -> tuple[dict, list[Path]]:
    if len(chain) >= MAX_EXTENDS:
        raise fail(chain[0], "extends", f"a chain of at most {MAX_EXTENDS} files, "
                                        f"{chain[-1].name} extends a file at depth {len(chain) + 1}")
    data = read_toml(path, what, fail, referrer=referrer, key="extends")
    if prepare is not None:
        prepare(path, data, len(chain))
    merged: dict = {}
    files: list[Path] = []
    ext = data.pop("extends", None)
    if ext is not None:
        if not isinstance(ext, str) or not ext:
            raise fail(path, "extends", f"a path (string) to another {what}")
        from workbench.inputs import resolve_path

        target = resolve_path(path.parent / ext, fail, referrer=path, key="extends", what=what)
        if target in chain or target == path:
            cycle = " -> ".join(p.name for p in (*chain, path, target))
            raise fail(path, "extends", f"a {what.removesuffix(' file')} that does not extend itself (cycle {cycle})")
        merged, files = _load(target, origin, (*chain, path), path, what, fail, prepare)
    return _merge(merged, data, origin, path, ""), [*files, path]
