"""Choosing Mitsuba's variant safely: ``cuda_ad_rgb``, ``llvm_ad_rgb`` or ``scalar_rgb``.

Mitsuba's LLVM backend needs libLLVM 17 or newer: with libLLVM 15 or 16 the first render
aborts the whole process ("LLVM ERROR: Cannot select ... fminimum"), which no ``try`` can
catch. So the library is chosen here *before* Mitsuba is imported, by file name only (a
bad libLLVM is never loaded, not even to ask its version), and Dr.Jit is pointed at it with
``DRJIT_LIBLLVM_PATH``. When no usable libLLVM exists, ``DRJIT_LIBLLVM_PATH`` is pointed at
a path that does not exist, so Dr.Jit cannot fall back to a bad one on its own.

Order of preference (unless a variant is requested):

1. ``cuda_ad_rgb`` when a usable NVIDIA GPU answers (``cuInit`` and at least one device);
2. ``llvm_ad_rgb`` when a libLLVM >= 17 is found (``DRJIT_LIBLLVM_PATH`` first, then the
   usual library folders, or the folders in ``SMEAR_LIBLLVM_SEARCH``);
3. ``scalar_rgb`` otherwise, with a warning that says why and how to fix it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import glob
import logging
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

#: Oldest libLLVM major version Mitsuba's LLVM variants work with.
MIN_LLVM = 17
LLVM_ENV = "DRJIT_LIBLLVM_PATH"
#: Folders to search for libLLVM instead of the usual ones (``os.pathsep``-separated).
SEARCH_ENV = "SMEAR_LIBLLVM_SEARCH"
#: Where Dr.Jit is pointed when no usable libLLVM exists (a path that never exists).
DISABLED_LLVM = "/nonexistent/libLLVM-disabled-by-smear.so"
VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")

_SEARCH = (
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
    "/usr/lib/llvm-*/lib",
    "/opt/homebrew/opt/llvm/lib",
    "/usr/local/opt/llvm/lib",
)


class VariantError(RuntimeError):
    """A requested variant cannot run here."""


@dataclass(frozen=True)
class LibLLVM:
    """A libLLVM shared library found on disk."""

    path: str
    major: int


@dataclass(frozen=True)
class VariantChoice:
    """The variant to use, the libLLVM for it (if any) and a one-line reason."""

    variant: str
    reason: str
    llvm_path: str | None = None
    fallback: bool = False


def llvm_major(path: str) -> int | None:
    """Major version of a libLLVM from its file name (or its symlink target's name).

    ``libLLVM-19.so``, ``libLLVM-19.so.1``, ``libLLVM.so.19.1``, ``libLLVM.so.19``,
    ``libLLVM-17.0.6.so`` and ``libLLVM.19.dylib`` all give 19/17; ``libLLVM.so`` is
    resolved through its symlink.
    """
    names = [os.path.basename(path)]
    try:
        names.append(os.path.basename(os.path.realpath(path)))
    except OSError:  # pragma: no cover (realpath rarely fails)
        pass
    for name in names:
        m = re.match(r"libLLVM[-.](\d+)(?:[.\d]*)(?:\.so|\.dylib)", name)
        if m is None:
            m = re.match(r"libLLVM\.(?:so|dylib)\.(\d+)", name)
        if m is not None:
            return int(m.group(1))
    return None


def find_libllvm(
    env: Mapping[str, str] | None = None, *, search: Iterable[str] = _SEARCH
) -> list[LibLLVM]:
    """Every libLLVM on disk whose version can be read, newest first.

    ``DRJIT_LIBLLVM_PATH`` (when set and present) comes first among equal versions.
    """
    env = os.environ if env is None else env
    if env.get(SEARCH_ENV):
        search = env[SEARCH_ENV].split(os.pathsep)
    found: dict[str, LibLLVM] = {}
    user = env.get(LLVM_ENV)
    candidates: list[str] = []
    if user and user != DISABLED_LLVM:
        candidates.append(user)
    for folder in search:
        for d in sorted(glob.glob(folder)):
            candidates += sorted(glob.glob(os.path.join(d, "libLLVM*.so*")))
            candidates += sorted(glob.glob(os.path.join(d, "libLLVM*.dylib")))
    for c in candidates:
        if not os.path.isfile(c):
            continue
        major = llvm_major(c)
        if major is None:
            continue
        real = os.path.realpath(c)
        if real not in found:
            found[real] = LibLLVM(path=c, major=major)
    libs = list(found.values())
    libs.sort(key=lambda lib: (-lib.major, lib.path != user))
    return libs


def cuda_usable() -> bool:
    """Whether an NVIDIA driver answers with at least one device (``cuInit`` + count)."""
    name = ctypes.util.find_library("cuda") or "libcuda.so.1"
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        return False
    try:
        if lib.cuInit(0) != 0:
            return False
        count = ctypes.c_int(0)
        return bool(lib.cuDeviceGetCount(ctypes.byref(count)) == 0 and count.value > 0)
    except (AttributeError, OSError):  # pragma: no cover (a broken driver library)
        return False


def choose_variant(
    requested: str | None = None,
    *,
    libs: list[LibLLVM],
    cuda: bool,
    available: Iterable[str] = VARIANTS,
) -> VariantChoice:
    """Pick the Mitsuba variant (pure logic; see the module notes).

    Parameters
    ----------
    requested : str, optional
        A variant name to force (``--variant``); an error if it cannot run here.
    libs : list of LibLLVM
        What :func:`find_libllvm` found.
    cuda : bool
        Whether a usable GPU answers.
    available : iterable of str
        Variants compiled into the installed Mitsuba.

    Raises
    ------
    VariantError
        The requested variant is unknown, not compiled in, or would crash here.
    """
    avail = set(available)
    good = [lib for lib in libs if lib.major >= MIN_LLVM]
    bad = [lib for lib in libs if lib.major < MIN_LLVM]
    if requested is not None:
        if requested not in avail:
            raise VariantError(
                f"variant {requested!r} is not available (installed: {', '.join(sorted(avail))})"
            )
        if requested.startswith("llvm_"):
            if not good:
                raise VariantError(f"variant {requested!r} needs {_llvm_advice(bad)}")
            return VariantChoice(
                requested, f"requested; libLLVM {good[0].major} at {good[0].path}", good[0].path
            )
        if requested.startswith("cuda_") and not cuda:
            raise VariantError(
                f"variant {requested!r} needs an NVIDIA GPU and driver; none answered"
            )
        return VariantChoice(requested, "requested", good[0].path if good else None)
    if cuda and "cuda_ad_rgb" in avail:
        return VariantChoice(
            "cuda_ad_rgb", "an NVIDIA GPU answered", good[0].path if good else None
        )
    if good and "llvm_ad_rgb" in avail:
        return VariantChoice(
            "llvm_ad_rgb", f"libLLVM {good[0].major} at {good[0].path}", good[0].path
        )
    if good:
        return VariantChoice(
            "scalar_rgb",
            "no GPU, and the installed Mitsuba has no llvm_ad_rgb variant; scalar_rgb is slower",
            None,
            fallback=True,
        )
    return VariantChoice(
        "scalar_rgb",
        f"no GPU, and Mitsuba's LLVM backend needs {_llvm_advice(bad)}; scalar_rgb is much slower",
        None,
        fallback=True,
    )


def _llvm_advice(bad: list[LibLLVM]) -> str:
    seen = f" (found only libLLVM {', '.join(str(b.major) for b in bad)})" if bad else ""
    return (
        f"libLLVM >= {MIN_LLVM}{seen}: install one (Debian/Ubuntu: apt-get install libllvm19) "
        f"or set {LLVM_ENV} to it"
    )


_ACTIVE: VariantChoice | None = None


def init_mitsuba(requested: str | None = None) -> tuple[Any, VariantChoice]:
    """Choose the variant, point Dr.Jit at a safe libLLVM, import Mitsuba and set it.

    Returns ``(mitsuba module, VariantChoice)``. Logs one line saying which variant and
    why (a warning when falling back to ``scalar_rgb``). Calling it again with another
    variant switches variants (the libLLVM choice is kept: Dr.Jit reads it once).
    """
    global _ACTIVE
    if _ACTIVE is not None and requested in (None, _ACTIVE.variant):
        import mitsuba as mi

        return mi, _ACTIVE
    import sys

    libs = find_libllvm()
    already = "mitsuba" in sys.modules or "drjit" in sys.modules
    choice = choose_variant(
        requested, libs=libs, cuda=cuda_usable(), available=_compiled_variants()
    )
    if choice.llvm_path is not None:
        os.environ[LLVM_ENV] = choice.llvm_path
    elif not already:
        os.environ[LLVM_ENV] = DISABLED_LLVM
    if choice.llvm_path is None and not already:
        # Dr.Jit reports the (deliberately) missing libLLVM on stderr at import: keep it quiet.
        quiet = _quiet_stderr()
        with quiet:
            import mitsuba as mi
        if quiet.text:
            log.debug("Dr.Jit at import: %s", quiet.text.strip())
    import mitsuba as mi

    mi.set_variant(choice.variant)
    (log.warning if choice.fallback else log.info)(
        "render variant %s: %s", choice.variant, choice.reason
    )
    _ACTIVE = choice
    return mi, choice


class _quiet_stderr:
    """Capture what C code writes to file descriptor 2 inside the block."""

    text = ""

    def __enter__(self) -> _quiet_stderr:
        import sys
        import tempfile

        sys.stderr.flush()
        self._tmp = tempfile.TemporaryFile(mode="w+b")
        self._saved = os.dup(2)
        os.dup2(self._tmp.fileno(), 2)
        return self

    def __exit__(self, *exc: object) -> None:
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._tmp.seek(0)
        self.text = self._tmp.read().decode(errors="replace")
        self._tmp.close()


def _compiled_variants() -> list[str]:
    """Variants in the installed Mitsuba, read without importing it (no backend starts)."""
    import sys

    if "mitsuba" in sys.modules:
        return [v for v in sys.modules["mitsuba"].variants() if v in VARIANTS]
    try:
        import importlib.util

        spec = importlib.util.find_spec("mitsuba")
    except (ImportError, ValueError):
        return []
    if spec is None or not spec.submodule_search_locations:
        return list(VARIANTS)
    root = Path(next(iter(spec.submodule_search_locations)))
    names = {p.name.split(".")[0] for p in root.iterdir()}
    return sorted(names & set(VARIANTS)) or list(VARIANTS)
