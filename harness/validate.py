"""Typed readers for config values: one validation layer for every config file and option.

Every parser of the harness (style files, scene files, run configs, study designs, command
line options) reads its values through these functions, so a value of the wrong type, out
of range or not finite is refused the same way, when the file is read, with one
:class:`~harness.errors.InputError` naming the file, the key, the value given and what is
allowed::

    style.toml: ops[1] (stepped): every must be an integer >= 1, got "x"

Rules
-----
- integers: a TOML integer; a float only when it is finite and integral (``2.0`` is 2);
  booleans are refused (``true`` is not 1).
- numbers: an integer or a float, finite (no ``nan``, ``inf``); no booleans, no strings.
- booleans: only TOML's ``true`` / ``false``; strings such as ``"no"`` or ``"true"`` and
  numbers are refused.
- strings; names (:func:`as_name`: at most :data:`MAX_NAME_LENGTH` characters, one line);
  choices (one of the listed strings), lists (non-empty where they must be, each
  item read by its own reader) and tables.

A :class:`Where` names the file and the prefix of the keys it reads (``"ops[1] (stepped): "``,
``"[render] "``, ``"inputs[0]"``); its methods read one key of a table, with a default.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from harness.errors import InputError

T = TypeVar("T")

#: How :func:`show` writes the common control characters (others as ``\\xNN``).
_ESCAPES = {"\n": "\\n", "\t": "\\t", "\r": "\\r"}

#: Longest rendering of a bad value in a message (longer ones are cut with "...").
_SHOW_MAX = 60


def show(value: Any) -> str:
    """A value as the message shows it: TOML-like (``"x"``, ``true``, ``nan``, ``[1, 2]``)."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
        # control characters escaped, so that a message stays on one line
        text = "".join(
            _ESCAPES.get(c, f"\\x{ord(c):02x}") if ord(c) < 32 or ord(c) == 127 else c for c in text
        )
    elif isinstance(value, float):
        text = "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        if math.isfinite(value):
            text = repr(value)
    elif isinstance(value, Mapping):
        text = "a table {" + ", ".join(f"{k} = {show(v)}" for k, v in value.items()) + "}"
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(show(v) for v in value) + "]"
    else:
        text = repr(value)
    return text if len(text) <= _SHOW_MAX else text[: _SHOW_MAX - 3] + "..."


def _fmt(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _range_text(
    ge: float | None, gt: float | None, le: float | None, lt: float | None
) -> str | None:
    lo = (
        (f"[{_fmt(ge)}", ge) if ge is not None else (f"({_fmt(gt)}", gt) if gt is not None else None
    )
    hi = (
        (f"{_fmt(le)}]", le) if le is not None else (f"{_fmt(lt)})", lt) if lt is not None else None
    )
    if lo and hi:
        return f"in {lo[0]}, {hi[0]}"
    if lo:
        return (">= " if ge is not None else "> ") + _fmt(lo[1])
    if hi:
        return ("<= " if le is not None else "< ") + _fmt(hi[1])
    return None


def _in_range(
    v: float, ge: float | None, gt: float | None, le: float | None, lt: float | None
) -> bool:
    return (
        (ge is None or v >= ge)
        and (gt is None or v > gt)
        and (le is None or v <= le)
        and (lt is None or v < lt)
    )


def fail(path: str | os.PathLike[str], key: str, expected: str, value: Any) -> InputError:
    """The error for ``key`` of ``path``: ``"<key> must be <expected>, got <value>"``."""
    return InputError(path, f"{key} must be {expected}, got {show(value)}")


# ----------------------------------------------------------------------------- values


def as_int(
    value: Any,
    path: str | os.PathLike[str],
    key: str,
    *,
    ge: int | None = None,
    gt: int | None = None,
    le: int | None = None,
    lt: int | None = None,
) -> int:
    """An integer (a finite integral float is accepted, a boolean is not) in range.

    Raises
    ------
    InputError
        ``"<path>: <key> must be an integer >= 1, got "x""`` and the like.
    """
    rng = _range_text(ge, gt, le, lt)
    expected = "an integer" + (f" {rng}" if rng else "")
    if isinstance(value, bool):
        raise fail(path, key, expected, value)
    if isinstance(value, numbers.Integral):
        v = int(value)
    elif isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer():
        v = int(float(value))
    else:
        raise fail(path, key, expected, value)
    if not _in_range(v, ge, gt, le, lt):
        raise fail(path, key, expected, value)
    return v


def as_float(
    value: Any,
    path: str | os.PathLike[str],
    key: str,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
) -> float:
    """A finite number (integer or float, not a boolean or a string) in range.

    Raises
    ------
    InputError
        ``"<path>: <key> must be a finite number > 0, got inf"`` and the like.
    """
    rng = _range_text(ge, gt, le, lt)
    expected = "a finite number" + (f" {rng}" if rng else "")
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise fail(path, key, expected, value)
    try:
        v = float(value)
    except OverflowError:
        raise fail(path, key, expected, value) from None
    if not math.isfinite(v) or not _in_range(v, ge, gt, le, lt):
        raise fail(path, key, expected, value)
    return v


def as_bool(value: Any, path: str | os.PathLike[str], key: str) -> bool:
    """A real boolean (TOML ``true`` / ``false``); strings and numbers are refused."""
    if isinstance(value, bool):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    raise fail(path, key, "true or false", value)


def as_str(value: Any, path: str | os.PathLike[str], key: str, *, nonempty: bool = True) -> str:
    """A string (non-empty unless ``nonempty=False``)."""
    if not isinstance(value, str) or (nonempty and not value):
        raise fail(path, key, "a non-empty string" if nonempty else "a string", value)
    return value


#: Longest name (of a style, a run, an input, a label) a config may give: names end up in
#: job labels, table rows, plot legends and terminal tables, where a 5,000-character name
#: costs seconds per figure and helps nobody.
MAX_NAME_LENGTH = 200


def as_name(value: Any, path: str | os.PathLike[str], key: str) -> str:
    """A name: a non-empty string of at most :data:`MAX_NAME_LENGTH` characters on one
    line (no control characters such as newlines).

    Raises
    ------
    InputError
        ``"<path>: <key> must be a name of at most 200 characters, got 5000 characters:
        "xxx...""``; ``"... must be a non-empty string, got 3"``; ``"... must be a name on
        one line (no control characters), got "a\\nb""``.
    """
    if not isinstance(value, str) or not value:
        raise fail(path, key, "a non-empty string", value)
    if len(value) > MAX_NAME_LENGTH:
        raise InputError(
            path,
            f"{key} must be a name of at most {MAX_NAME_LENGTH} characters, got "
            f"{len(value)} characters: {show(value)}",
        )
    if any(ord(c) < 32 or ord(c) == 127 for c in value):
        raise fail(path, key, "a name on one line (no control characters)", value)
    return value


def as_choice(value: Any, choices: Collection[str], path: str | os.PathLike[str], key: str) -> str:
    """One of the strings ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise fail(path, key, "one of " + ", ".join(show(c) for c in choices), value)
    return value


def as_table(value: Any, path: str | os.PathLike[str], key: str) -> Mapping[str, Any]:
    """A table (a mapping)."""
    if not isinstance(value, Mapping):
        raise fail(path, key, "a table", value)
    return value


def as_list(
    value: Any,
    path: str | os.PathLike[str],
    key: str,
    item: Callable[[Any, str], T] | None = None,
    *,
    nonempty: bool = True,
    length: int | None = None,
) -> list[T]:
    """A list, each item read by ``item(value, key_of_item)`` (``key[j]``).

    ``nonempty`` refuses ``[]``; ``length`` asks for exactly that many items.
    """
    if length is not None:
        expected = f"a list of {length} items"
    else:
        expected = "a non-empty list" if nonempty else "a list"
    if not isinstance(value, list | tuple) or (nonempty and not value):
        raise fail(path, key, expected, value)
    if length is not None and len(value) != length:
        raise fail(path, key, expected, value)
    if item is None:
        return list(value)
    return [item(v, f"{key}[{j}]") for j, v in enumerate(value)]


def check_keys(
    table: Mapping[str, Any], allowed: Collection[str], path: str | os.PathLike[str], what: str
) -> None:
    """Refuse keys of ``table`` not in ``allowed`` (naming the first one and the allowed)."""
    for key in table:
        if key not in allowed:
            known = ", ".join(sorted(allowed)) or "none"
            raise InputError(path, f"unknown key {key!r} in {what} (allowed: {known})")


# ----------------------------------------------------------------------------- keyed reads

_MISSING: Any = object()


@dataclass(frozen=True)
class Where:
    """A file and the prefix of the keys read from one of its tables.

    ``key(name)`` joins the prefix and a key: a prefix ending in a space, ``.`` or ``:`` is
    followed directly (``"[render] width"``, ``"ops[1] (stepped): every"``), any other by a
    dot (``"inputs[0].fps"``).
    """

    path: str
    prefix: str = ""

    def key(self, name: str) -> str:
        if not self.prefix or self.prefix.endswith((" ", ".", ":")):
            return f"{self.prefix}{name}"
        return f"{self.prefix}.{name}"

    def sub(self, name: str) -> Where:
        """The :class:`Where` of a nested table or item (``name`` may be ``"ops[2]"``)."""
        return Where(self.path, self.key(name))

    def error(self, problem: str) -> InputError:
        """An :class:`InputError` of this file, ``problem`` after the prefix."""
        head = self.prefix.rstrip(" .:")
        return InputError(self.path, f"{head}: {problem}" if head else problem)

    def _get(self, table: Mapping[str, Any], name: str, default: Any) -> Any:
        if name in table:
            return table[name]
        if default is _MISSING:
            raise InputError(self.path, f"{self.key(name)} is required")
        return default

    def get_int(
        self, table: Mapping[str, Any], name: str, default: Any = _MISSING, **rng: Any
    ) -> Any:
        """``table[name]`` as :func:`as_int` (``default`` when absent, returned as is)."""
        v = self._get(table, name, default)
        return v if name not in table else as_int(v, self.path, self.key(name), **rng)

    def get_float(
        self, table: Mapping[str, Any], name: str, default: Any = _MISSING, **rng: Any
    ) -> Any:
        """``table[name]`` as :func:`as_float` (``default`` when absent, returned as is)."""
        v = self._get(table, name, default)
        return v if name not in table else as_float(v, self.path, self.key(name), **rng)

    def get_bool(self, table: Mapping[str, Any], name: str, default: Any = _MISSING) -> Any:
        """``table[name]`` as :func:`as_bool` (``default`` when absent, returned as is)."""
        v = self._get(table, name, default)
        return v if name not in table else as_bool(v, self.path, self.key(name))

    def get_str(
        self, table: Mapping[str, Any], name: str, default: Any = _MISSING, *, nonempty: bool = True
    ) -> Any:
        """``table[name]`` as :func:`as_str` (``default`` when absent, returned as is)."""
        v = self._get(table, name, default)
        return v if name not in table else as_str(v, self.path, self.key(name), nonempty=nonempty)

    def get_name(self, table: Mapping[str, Any], name: str, default: Any = _MISSING) -> Any:
        """``table[name]`` as :func:`as_name` (``default`` when absent, returned as is)."""
        v = self._get(table, name, default)
        return v if name not in table else as_name(v, self.path, self.key(name))

    def get_choice(
        self,
        table: Mapping[str, Any],
        name: str,
        choices: Collection[str],
        default: Any = _MISSING,
    ) -> Any:
        """``table[name]`` as :func:`as_choice` (``default`` when absent, returned as is)."""
        v = self._get(table, name, default)
        return v if name not in table else as_choice(v, choices, self.path, self.key(name))

    def get_table(self, table: Mapping[str, Any], name: str, default: Any = _MISSING) -> Any:
        """``table[name]`` as :func:`as_table` (``default`` when absent, returned as is)."""
        v = self._get(table, name, default)
        return v if name not in table else as_table(v, self.path, self.key(name))

    def get_list(
        self,
        table: Mapping[str, Any],
        name: str,
        item: Callable[[Any, str], T] | None = None,
        default: Any = _MISSING,
        *,
        nonempty: bool = True,
        length: int | None = None,
    ) -> Any:
        """``table[name]`` as :func:`as_list` (``default`` when absent, returned as is)."""
        v = self._get(table, name, default)
        if name not in table:
            return v
        return as_list(v, self.path, self.key(name), item, nonempty=nonempty, length=length)

    def check_keys(self, table: Any, allowed: Collection[str], what: str) -> Mapping[str, Any]:
        """``table`` as a table whose keys are all in ``allowed`` (see :func:`check_keys`)."""
        if not isinstance(table, Mapping):
            raise InputError(self.path, f"{what} must be a table, got {show(table)}")
        check_keys(table, allowed, self.path, what)
        return table


def int_item(path: str | os.PathLike[str], **rng: Any) -> Callable[[Any, str], int]:
    """An item reader for :func:`as_list`: integers in range."""
    return lambda v, key: as_int(v, path, key, **rng)


def float_item(path: str | os.PathLike[str], **rng: Any) -> Callable[[Any, str], float]:
    """An item reader for :func:`as_list`: finite numbers in range."""
    return lambda v, key: as_float(v, path, key, **rng)


# ----------------------------------------------------------------------------- inputs


def parse_frames(value: Any, path: str | os.PathLike[str], key: str) -> tuple[Any, Any]:
    """A frame range ``"A:B"`` (Python slice; either side may be empty) as ``(start, stop)``."""
    from harness.io.load import parse_frame_range

    if not isinstance(value, str):
        raise fail(path, key, 'a frame range "A:B" (a string)', value)
    try:
        return parse_frame_range(value)
    except ValueError:
        raise fail(path, key, 'a frame range "A:B" with integers', value) from None


def check_clip(value: Any, path: str | os.PathLike[str], key: str) -> str | int:
    """A glTF clip: a name (non-empty string) or an index (integer >= 0)."""
    if isinstance(value, str) and value:
        return value
    if isinstance(value, numbers.Integral) and not isinstance(value, bool) and int(value) >= 0:
        return int(value)
    raise fail(path, key, "a clip name or an index >= 0", value)


def source_frame_count(
    source: str,
    *,
    clip: str | int | None,
    fps: float | None,
    where: Where,
) -> int | None:
    """How many frames ``source`` has, found cheaply (no geometry is read), or ``None``
    when that cannot be told without loading it.

    Checks what can be checked at load time: a ``builtin:`` name is known, a file or folder
    exists, a glTF clip exists (names and key times only, :func:`harness.io.gltf.list_clips`),
    a clip is only asked of a glTF file.

    Raises
    ------
    InputError
        Naming ``where`` (the config file and the input's key) and the problem.
    """
    from harness.io.load import BUILTIN_PREFIX, GLTF_SUFFIXES, MESH_SUFFIXES

    rate = 24.0 if fps is None else fps
    if source.startswith(BUILTIN_PREFIX):
        import inspect

        from harness.procedural import BUILTINS

        name = source[len(BUILTIN_PREFIX) :]
        if name not in BUILTINS:
            raise fail(
                where.path,
                where.key("source"),
                "builtin:NAME with NAME one of " + ", ".join(sorted(BUILTINS)),
                source,
            )
        if clip is not None:
            raise where.error("built-in inputs have no clips")
        default = inspect.signature(BUILTINS[name]).parameters.get("n_frames")
        n = None if default is None else default.default
        return n if isinstance(n, int) else None
    import glob as globmod
    from pathlib import Path

    p = Path(source)
    suffix = p.suffix.lower()
    if globmod.has_magic(source):
        if not globmod.glob(source):
            raise where.error(f"source {source}: no files match this pattern")
    elif not p.exists():
        raise where.error(f"source {source}: no such file or folder")
    if suffix in GLTF_SUFFIXES:
        from harness.io.gltf import list_clips

        clips = list_clips(p)
        if not clips:
            raise where.error(f"source {source} has no animation clip")
        names = [c.name for c in clips]
        if clip is None:
            info = clips[0]
        elif isinstance(clip, int):
            if not 0 <= clip < len(clips):
                raise fail(
                    where.path, where.key("clip"), f"a clip index in [0, {len(clips)})", clip
                )
            info = clips[clip]
        elif clip in names:
            info = clips[names.index(clip)]
        else:
            raise fail(
                where.path,
                where.key("clip"),
                "one of the clips of the file (" + ", ".join(show(n) for n in names) + ")",
                clip,
            )
        return math.floor((info.end - info.start) * rate + 1e-9) + 1
    if clip is not None:
        raise where.error("only glTF inputs have animation clips")
    if suffix == ".npz":
        return _npz_frame_count(p)
    if p.is_dir() or globmod.has_magic(source) or suffix in MESH_SUFFIXES:
        from harness.io.meshseq import find_mesh_files

        try:
            files, _ = find_mesh_files(source)
        except InputError as err:
            raise where.error(f"source {source}: {err.problem}") from None
        return len(files)
    raise where.error(
        f"source {source}: unknown input format (expected .gltf, .glb, .npz, a folder or "
        "glob of .obj/.ply frames, or builtin:NAME)"
    )


def _npz_frame_count(path: Any) -> int | None:
    """Frames of an NPZ cache from the header of its ``positions`` array (``None`` when
    the header cannot be read: the loader reports why)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z, z.open("positions.npy") as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, _ = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _, _ = np.lib.format.read_array_header_2_0(fh)
    except Exception:  # any failure: leave it to the loader's message
        return None
    return int(shape[0]) if len(shape) == 3 else None


def check_frame_range(
    frames: tuple[int | None, int | None] | None,
    n_frames: int | None,
    where: Where,
    *,
    text: str | None = None,
) -> int | None:
    """Frames kept by ``frames`` (a ``(start, stop)`` slice) out of ``n_frames``.

    Raises
    ------
    InputError
        When the range starts or ends past the end of the clip, or keeps fewer than 2 frames.
    """
    if n_frames is None:
        return None
    if frames is None:
        return n_frames
    start, stop = frames
    shown = (
        text
        if text is not None
        else f"{'' if start is None else start}:{'' if stop is None else stop}"
    )
    key = where.key("frames")
    if (start is not None and start >= n_frames) or (stop is not None and stop > n_frames):
        raise InputError(
            where.path,
            f"{key} = {show(shown)} goes past the end of the input "
            f"({n_frames} frames: the widest range is 0:{n_frames})",
        )
    kept = len(range(n_frames)[slice(start, stop)])
    if kept < 2:
        raise InputError(
            where.path,
            f"{key} = {show(shown)} keeps {kept} of {n_frames} frames; at least 2 needed",
        )
    return kept
