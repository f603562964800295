"""The one place coordpf compiles code: numba's ``njit`` with the project's options.

- ``cache=True``: the machine code is written to disk on first use and loaded from
  there afterwards, so the compile cost is paid once per machine and source version.
  The cache lives in a directory named by a digest of the package's sources and the
  numba version (:data:`CACHE_DIR`, under ``$NUMBA_CACHE_DIR`` if set, else
  ``$XDG_CACHE_HOME/coordpf`` or ``~/.cache/coordpf``): numba checks only the
  timestamp of a kernel's own file, so a change to an equation it inlines from
  another module would otherwise load stale machine code.
- ``error_model="numpy"``: a division by zero gives inf/NaN as numpy does (no
  exception, no check in the loop), so a compiled equation returns what the same
  equation does on arrays.
- no ``fastmath``: IEEE semantics, no reassociation, so the compiled arithmetic is
  the written arithmetic (the numerical contract of ``tests/test_compiled_step.py``).

Shared equations are plain functions written with arithmetic and numpy ufuncs only,
marked :func:`equation` in the module that owns them: numpy callers pass arrays, the
kernels compile them with :func:`compiled` and call them on numbers. So each equation
is written once.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pathlib
import types
from collections.abc import Callable
from typing import Any, TypeVar

import numba

F = TypeVar("F", bound=Callable[..., Any])
_PACKAGE = pathlib.Path(__file__).resolve().parent


def _cache_dir() -> str | None:
    """A writable cache directory for this source version, or None (no disk cache)."""
    digest = hashlib.sha256(numba.__version__.encode())
    for path in sorted(_PACKAGE.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    parent = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "coordpf")
    target = os.path.join(parent, f"numba-{digest.hexdigest()[:16]}")
    try:
        os.makedirs(target, exist_ok=True)
    except OSError:
        return None
    return target if os.access(target, os.W_OK) else None


#: where the compiled kernels are cached (None: compiled in memory, each process)
CACHE_DIR = _cache_dir()
if CACHE_DIR is not None:
    numba.config.CACHE_DIR = CACHE_DIR  # read when a cached function is declared
OPTIONS: dict[str, Any] = {"cache": CACHE_DIR is not None, "error_model": "numpy",
                           "nogil": True}


def njit(fn: F) -> F:
    """``numba.njit`` with :data:`OPTIONS` (a kernel or a compiled helper)."""
    return numba.njit(**OPTIONS)(fn)  # type: ignore[no-any-return]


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
    return numba.njit(inline="always", **OPTIONS)(clone)
