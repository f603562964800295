"""Shared plumbing of the ``coordpf`` subcommands: one-line errors, extras, output paths.

Every user error of a subcommand is one line on stderr and exit status 2; ``--debug``
(accepted by ``coordpf`` and every subcommand) shows the traceback instead. It lives in
the lowest layer because every layer's subcommand (``demo`` in baselines, ``train`` and
``eval`` in agents, ``bench`` in benchmarks) uses it.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path as FsPath
from typing import Any, NoReturn

#: which ``pip install`` brings a module (tensorboard, tqdm and rich come with [rl])
INSTALL = {"torch": "rl", "stable_baselines3": "rl", "tensorboard": "rl", "tqdm": "rl",
           "rich": "rl", "matplotlib": "plot", "ray": "ray", "casadi": "mpc", "optuna": "tune",
           "torchrl": "marl", "tensordict": "marl"}


class UsageError(ValueError):
    """A user error: printed as one line, exit status 2."""


class CommandParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (``prog: message``) and which knows
    ``--debug``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.add_argument("--debug", action="store_true",
                          help="show the full traceback of an error")

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: {message} (see --help)", file=sys.stderr)
        raise SystemExit(2)


def wants_debug(argv: Sequence[str]) -> bool:
    """Whether ``--debug`` is among the arguments (before they are parsed)."""
    return "--debug" in argv


def run_command(prog: str, body: Callable[[], int], debug: bool) -> int:
    """Run a subcommand body: user errors become one line on stderr and status 2.

    ValueError (every input check of the project raises it), missing files and
    missing extras are user errors; ``debug`` re-raises them with their traceback.
    """
    try:
        return int(body() or 0)
    except ModuleNotFoundError as err:
        if debug:
            raise
        print(f"{prog}: this {missing_extra_message(err.name or str(err))}", file=sys.stderr)
    except (ValueError, OSError) as err:
        if debug:
            raise
        text = str(err).splitlines()[0] if str(err) else type(err).__name__
        if isinstance(err, OSError) and err.filename is not None and str(err.filename) not in text:
            text = f"{text}: {err.filename}"
        print(f"{prog}: {text}", file=sys.stderr)
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return 2


def missing_extra_message(module: str) -> str:
    """``needs the Python package 'MODULE' (not installed): pip install "coordpf[EXTRA]"``."""
    top = module.split(".")[0]
    extra = INSTALL.get(top)
    how = f'pip install "coordpf[{extra}]"' if extra else f"pip install {top}"
    return f"needs the Python package {top!r} (not installed): {how}"


def require(modules: Iterable[str], what: str) -> None:
    """Raise UsageError naming the ``pip install`` when one of ``modules`` is missing.

    Called before any work, so a missing extra never surfaces after a long run.
    """
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError as err:
            raise UsageError(f"{what} {missing_extra_message(name)}") from err


def check_output_dir(path: str | os.PathLike[str], option: str = "--out") -> FsPath:
    """Check that ``path`` is, or can be created as, a writable directory (creates nothing).

    Raises:
        UsageError: naming the option, the path and what is wrong with it.
    """
    p = FsPath(path)
    if str(path) == "":
        raise UsageError(f"{option} must be a directory path, got ''")
    if p.exists() and not p.is_dir():
        raise UsageError(f"{option} {str(p)!r} exists and is not a directory")
    probe = p
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"{option} {str(p)!r}: {str(probe)!r} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {str(p)!r}: {str(probe)!r} is not writable")
    return p


def check_output_file(path: str | os.PathLike[str], option: str) -> FsPath:
    """Check that ``path`` can be written as a file (its folder may be created)."""
    p = FsPath(path)
    if p.is_dir() or str(path).endswith(os.sep):
        raise UsageError(f"{option} {str(p)!r} is a directory; give a file name")
    check_output_dir(p.parent if str(p.parent) else ".", option)
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{option} {str(p)!r} is not writable")
    return p


#: seconds a Ray address HOST:PORT has to accept a TCP connection before it is refused
CONNECT_TIMEOUT_S = 10.0


def check_ray_address(address: str, option: str,
                      timeout: float = CONNECT_TIMEOUT_S) -> str:
    """Check that a Ray cluster address ``HOST:PORT`` (or ``ray://HOST:PORT``) accepts a
    TCP connection within ``timeout`` seconds, so that a wrong address is a one-line
    error instead of Ray's minutes of retries; ``local`` and ``auto`` pass unchecked.

    Raises:
        UsageError: naming the option, the address and why it cannot be used.
    """
    import socket

    if address in ("local", "auto"):
        return address
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError(f"{option} must be local, auto or HOST:PORT (a Ray cluster's "
                         f"address, e.g. 10.0.0.1:6379), got {address!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as err:
        raise UsageError(f"{option} {address!r}: no Ray cluster answers there within "
                         f"{timeout:g} s ({err.strerror or err})") from None
    return address
