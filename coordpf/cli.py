"""The ``coordpf`` command: ``demo``, ``train``, ``eval``, ``bench`` and ``tune`` subcommands.

Each subcommand lives in the layer it belongs to and is imported only when called, so
the env itself needs neither matplotlib nor torch.
"""

from __future__ import annotations

import importlib
import sys

from coordpf_env.commandline import run_command, wants_debug

COMMANDS = {
    "demo": ("baselines.demo", "run the paper's scenario with the reference controller"),
    "train": ("agents.train", "train PPO: SB3 ([rl] extra) or RLlib ([ray] extra)"),
    "eval": ("agents.evaluate", "evaluate a policy with the S7 metrics"),
    "bench": ("benchmarks.suite", "the formation-error benchmark suite"),
    "tune": ("benchmarks.tuning",
             "tune a classical policy's gains per scenario (Optuna, Ray Tune)"),
}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``coordpf`` console script."""
    from coordpf_env import __version__

    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["--debug"]:  # ``coordpf --debug CMD ...`` = ``coordpf CMD ... --debug``
        args = [a for a in args if a != "--debug"]
        args = [*args, "--debug"] if args else []
    if args[:1] == ["--version"]:
        print(f"coordpf {__version__}")
        return 0
    if not args:
        print(f"coordpf: missing command; choose from {list(COMMANDS)} (coordpf --help)",
              file=sys.stderr)
        return 2
    if args[0] in ("-h", "--help"):
        print(f"usage: coordpf [--debug] {{{','.join(COMMANDS)}}} [options]   "
              "(coordpf --version)\n")
        for name, (_, text) in COMMANDS.items():
            print(f"  {name:6s} {text}")
        print("\nEvery user error is one line on stderr with exit status 2; --debug shows the "
              "traceback.\nRun folders of coordpf train are data files (no pickle); legacy "
              "SB3 folders need --trust\n(loading them runs code stored in their files).")
        return 0
    if args[0] not in COMMANDS:
        print(f"coordpf: unknown command {args[0]!r}; choose from {sorted(COMMANDS)}",
              file=sys.stderr)
        return 2
    name = args[0]
    return run_command(f"coordpf {name}",
                       lambda: importlib.import_module(COMMANDS[name][0]).main(args[1:]),
                       wants_debug(args))


if __name__ == "__main__":
    sys.exit(main())
