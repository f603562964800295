"""The one place coordpf compiles code: numba's ``njit`` with the project's options.

- ``cache=True``: the machine code is written to disk on first use and loaded from
  there afterwards, so the compile cost is paid once per machine and source version.
  The cache lives in a directory named by a digest of the package's sources and the
  numba version (:data:`CACHE_DIR`, under ``$NUMBA_CACHE_DIR`` if set, else
  ``$XDG_CACHE_HOME/coordpf`` or ``~/.cache/coordpf``): numba checks only the
  timestamp of a kernel's own file, so a change to an equation it inlines from
  another module would otherwise load stale machine code. Numba picks a function's
  cache directory when the function is declared, from ``numba.config.CACHE_DIR``:
  :func:`njit` and :func:`compiled` set it to :data:`CACHE_DIR` for their own
  declarations only and restore it at once, so other numba users in the process
  keep theirs.
- ``error_model="numpy"``: a division by zero gives inf/NaN as numpy does (no
  exception, no check in the loop), so a compiled equation returns what the same
  equation does on arrays.
- no ``fastmath``: IEEE semantics, no reassociation, so the compiled arithmetic is
  the written arithmetic (the numerical contract of ``tests/test_compiled_step.py``).
- ``_nrt=False``: numba's reference counting is off. The kernels allocate nothing (the
  caller passes every output array), and with counting on every call of a helper that
  takes arrays costs two atomic operations per array (~30 ns here, more than a path
  look-up).

Shared equations are plain functions written with arithmetic and numpy ufuncs only,
marked :func:`equation` in the module that owns them: numpy callers pass arrays, the
kernels compile them with :func:`compiled` and call them on numbers. So each equation
is written once.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pathlib
import types
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import numba
import numpy as np
from numba.extending import overload

F = TypeVar("F", bound=Callable[..., Any])
#: the package whose sources the kernels are compiled from
PACKAGE = pathlib.Path(__file__).resolve().parent


def source_digest(directory: pathlib.Path) -> str:
    """A digest of the ``*.py`` files of ``directory`` (names and bytes) and numba's version."""
    digest = hashlib.sha256(numba.__version__.encode())
    for path in sorted(directory.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _cache_dir() -> str | None:
    """A writable cache directory for this source version, or None (no disk cache)."""
    parent = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "coordpf")
    target = os.path.join(parent, f"numba-{source_digest(PACKAGE)}")
    try:
        os.makedirs(target, exist_ok=True)
    except OSError:
        return None
    return target if os.access(target, os.W_OK) else None


#: where the compiled kernels are cached (None: compiled in memory, each process)
CACHE_DIR = _cache_dir()
OPTIONS: dict[str, Any] = {"cache": CACHE_DIR is not None, "error_model": "numpy",
                           "nogil": True, "_nrt": False}


@contextlib.contextmanager
def _declaring() -> Iterator[None]:
    """numba's cache directory is :data:`CACHE_DIR` while a function is declared (numba
    reads ``config.CACHE_DIR`` then, to place the function's cache), and what it was
    before afterwards."""
    config: Any = numba.config
    saved = config.CACHE_DIR
    if CACHE_DIR is not None:
        config.CACHE_DIR = CACHE_DIR
    try:
        yield
    finally:
        config.CACHE_DIR = saved


def njit(fn: F) -> F:
    """``numba.njit`` with :data:`OPTIONS`: a kernel, or a helper called by kernels."""
    with _declaring():
        return numba.njit(**OPTIONS)(fn)


def where(condition: Any, a: Any, b: Any) -> Any:
    """``np.where`` for shared equations: on arrays it is ``np.where``; compiled, on
    numbers, ``a if condition else b`` (numba's ``np.where`` of numbers allocates a 0-d
    array per call)."""
    return np.where(condition, a, b)


@overload(where)
def _where_compiled(condition: Any, a: Any, b: Any) -> Any:
    def impl(condition: Any, a: Any, b: Any) -> Any:  # pragma: no cover - compiled
        return a if condition else b
    return impl


def equation(fn: F) -> F:
    """Mark ``fn`` as a shared equation (returned unchanged): numpy code calls it on
    arrays, :func:`compiled` compiles it for the kernels, with the shared equations it
    calls compiled too."""
    fn.__coordpf_equation__ = True  # type: ignore[attr-defined]
    return fn


@functools.cache
def compiled(fn: Callable[..., Any]) -> Any:
    """The compiled scalar form of a shared equation ``fn`` (inlined into its callers)."""
    scope = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        if getattr(scope.get(name), "__coordpf_equation__", False):
            scope[name] = compiled(scope[name])
    clone = types.FunctionType(fn.__code__, scope, fn.__name__, fn.__defaults__,
                               fn.__closure__)
    clone.__qualname__, clone.__module__ = fn.__qualname__, fn.__module__
    with _declaring():
        return numba.njit(inline="always", **OPTIONS)(clone)
