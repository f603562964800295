"""A catalogue of ``coordpf`` misuses, classified as the fuzz run does: a clear one-line
error with exit status 2, accepted and fine, or bad (a traceback, another status, a
multi-line message, or a file written before the error)."""

from __future__ import annotations

import dataclasses
import shutil
import sys
from pathlib import Path

import pytest

from coordpf import cli
from coordpf_env.scenario import SCENARIOS

ERROR, FINE = "clear error", "accepted and fine"
LEGACY = Path(__file__).with_name("data") / "ppo_v0_legacy"
TRAIN = ["train", "ppo", "--scenario", "line"]


def classify(rc: int | None, err: str, raised: BaseException | None) -> str:
    """The fuzz run's classes (argparse's SystemExit counts as an exit status)."""
    if isinstance(raised, SystemExit):
        rc, raised = raised.code if isinstance(raised.code, int) else 1, None
    if raised is not None:
        return "bad"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if rc == 0:
        return FINE
    if rc == 2 and len(lines) == 1 and "Traceback" not in err:
        return ERROR
    return "bad"


@pytest.fixture()
def ws(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A scratch folder with a file, a non-empty folder and a short paper scenario."""
    from agents import evaluate
    from baselines import demo

    (tmp_path / "afile").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "notes.txt").write_text("mine")
    (tmp_path / "rllib_run").mkdir()  # a coordpf train rllib run folder's marker
    (tmp_path / "rllib_run" / "rllib_run.json").write_text('{"format": "coordpf-rllib"}')
    shutil.copytree(LEGACY, tmp_path / "legacy")
    short = {k: dataclasses.replace(v, horizon=2.0) for k, v in SCENARIOS.items()}
    def get(name: object) -> object:
        return short[name] if isinstance(name, str) else name

    monkeypatch.setattr(evaluate, "get_scenario", get)
    monkeypatch.setattr(demo, "get_scenario", get)
    monkeypatch.chdir(tmp_path)
    return tmp_path


#: (name, argv, modules made unimportable, expected class, a word the message must hold)
CATALOGUE: list[tuple[str, list[str], tuple[str, ...], str, str]] = [
    ("no command", [], (), ERROR, "missing command"),
    ("unknown command", ["fly"], (), ERROR, "unknown command"),
    ("train without algorithm", ["train"], (), ERROR, "missing algorithm"),
    ("train unknown algorithm", ["train", "td3"], (), ERROR, "unknown algorithm"),
    ("train misspelt PPO key", [*TRAIN, "--out", "new", "--set", "ppo.learnin_rate=1e-4"], (),
     ERROR, "did you mean 'learning_rate'"),
    ("train misspelt policy kwarg", [*TRAIN, "--out", "new", "--set",
                                     "ppo.policy_kwargs.netarch=[8]"], (), ERROR, "net_arch"),
    ("train key coordpf sets itself", [*TRAIN, "--out", "new", "--set", "ppo.seed=3"], (),
     ERROR, "ppo.seed"),
    ("train unknown top-level key", [*TRAIN, "--out", "new", "--set", "nworlds=3"], (), ERROR,
     "unknown config key"),
    ("train --set without =", [*TRAIN, "--out", "new", "--set", "learning_rate"], (), ERROR,
     "key.sub=value"),
    ("train PPO value rule", [*TRAIN, "--out", "new", "--n-worlds", "1", "--set",
                              "ppo.batch_size=1", "--set", "tensorboard=false"], (), ERROR,
     "ppo.batch_size must be an integer >= 2, got 1"),
    ("train SAC value rule", ["train", "sac", "--scenario", "line", "--out", "new", "--set",
                              "sac.tau=0"], (), ERROR, "sac.tau must be a number in (0, 1], got 0"),
    ("train unknown residual", [*TRAIN, "--out", "new", "--residual", "pid"], (), ERROR,
     "residual.policy must be one of ['lyapunov'], got 'pid'"),
    ("train zero timesteps", [*TRAIN, "--out", "new", "--timesteps", "0"], (), ERROR,
     "timesteps"),
    ("train non-integer timesteps", [*TRAIN, "--timesteps", "lots"], (), ERROR, "invalid int"),
    ("train without --out", [*TRAIN, "--timesteps", "10"], (), ERROR, "out"),
    ("train into a non-empty folder", [*TRAIN, "--out", "full"], (), ERROR, "not empty"),
    ("train --out a file", [*TRAIN, "--out", "afile"], (), ERROR, "not a directory"),
    ("train --out below a file", [*TRAIN, "--out", "afile/run"], (), ERROR, "is a file"),
    ("train --overwrite a folder that is no run", [*TRAIN, "--out", "full", "--overwrite"], (),
     ERROR, "not a coordpf run folder"),
    ("train --resume a missing run", [*TRAIN, "--out", "nothing", "--resume"], (), ERROR,
     "--resume needs"),
    ("train --resume a legacy run", [*TRAIN, "--out", "legacy", "--resume"], (), ERROR,
     "config.json"),
    ("train --resume and --overwrite", [*TRAIN, "--out", "x", "--resume", "--overwrite"], (),
     ERROR, "not allowed with"),
    ("train unknown scenario", ["train", "ppo", "--scenario", "moon", "--out", "new"], (),
     ERROR, "scenario must be one of"),
    ("train missing --config file", [*TRAIN, "--out", "new", "--config", "none.json"], (),
     ERROR, "not readable JSON"),
    ("train without the rl extra", [*TRAIN, "--out", "new"], ("stable_baselines3",), ERROR,
     'pip install "coordpf[rl]"'),
    ("train without tensorboard", [*TRAIN, "--out", "new"], ("tensorboard",), ERROR,
     'pip install "coordpf[rl]"'),
    ("eval unknown policy name", ["eval", "--policy", "nonsense"], (), ERROR,
     "no such file or directory"),
    ("eval missing path", ["eval", "--policy", "runs/none"], (), ERROR,
     "no such file or directory"),
    ("eval without --policy", ["eval"], (), ERROR, "--policy"),
    ("eval zero episodes", ["eval", "--policy", "zero", "--episodes", "0"], (), ERROR,
     "episodes must be"),
    ("eval negative seed", ["eval", "--policy", "zero", "--seed", "-1"], (), ERROR,
     "seed must be"),
    ("eval unknown scenario", ["eval", "--policy", "zero", "--scenario", "moon"], (), ERROR,
     "invalid choice"),
    ("eval --json a folder", ["eval", "--policy", "zero", "--json", "full"], (), ERROR,
     "is a directory"),
    ("eval --json below a file", ["eval", "--policy", "zero", "--json", "afile/m.json"], (),
     ERROR, "not a directory"),
    ("eval bad gain", ["eval", "--policy", "lyapunov:gamma=x"], (), ERROR,
     "gamma = 'x': must be a number"),
    ("eval ppo with parameters", ["eval", "--policy", "ppo:x=1"], (), ERROR, "no parameters"),
    ("eval legacy without --trust", ["eval", "--policy", "legacy"], (), ERROR, "--trust"),
    ("eval ppo without the rl extra", ["eval", "--policy", "ppo"], ("stable_baselines3",),
     ERROR, 'pip install "coordpf[rl]"'),
    ("bench --out a file", ["bench", "--suite", "mini", "--policy", "zero", "--out", "afile"],
     (), ERROR, "not a directory"),
    ("bench unknown policy", ["bench", "--policy", "bogus"], (), ERROR,
     "no such file or directory"),
    ("bench zero workers", ["bench", "--workers", "0"], (), ERROR, "--workers"),
    ("bench unknown suite", ["bench", "--suite", "big"], (), ERROR, "invalid choice"),
    ("bench unknown suite version", ["bench", "--suite-version", "v0"], (), ERROR,
     "invalid choice"),
    ("bench v2 scenario in suite v1", ["bench", "--policy", "zero", "--suite-version", "v1",
                                       "--scenarios", "paper@lossy"], (), ERROR,
     "unknown suite v1 scenario"),
    ("bench unknown scenario", ["bench", "--policy", "zero", "--scenarios", "paper@storm"], (),
     ERROR, "--scenarios"),
    ("bench unknown reference", ["bench", "--policy", "zero", "--reference", "lyap"], (),
     ERROR, "not one of the policies"),
    ("bench default policies without the rl extra", ["bench", "--suite", "mini"],
     ("stable_baselines3",), ERROR, "choose others with --policy"),
    ("bench without matplotlib", ["bench", "--suite", "mini", "--policy", "zero"],
     ("matplotlib",), ERROR, 'pip install "coordpf[plot]"'),
    ("bench legacy without --trust", ["bench", "--policy", "legacy"], (), ERROR, "--trust"),
    ("demo --out a file", ["demo", "--out", "afile"], (), ERROR, "not a directory"),
    ("demo bad gamma", ["demo", "--gamma", "-1"], (), ERROR, "gamma"),
    ("demo unknown scenario", ["demo", "--scenario", "moon"], (), ERROR, "invalid choice"),
    ("demo without matplotlib", ["demo", "--out", "d"], ("matplotlib",), ERROR,
     'pip install "coordpf[plot]"'),
    ("train --set also given by its flag", [*TRAIN, "--out", "new", "--set", "timesteps=abc",
                                            "--timesteps", "100"], (), ERROR,
     "timesteps is also given by --timesteps 100"),
    ("train --set out also given by --out", [*TRAIN, "--out", "new", "--set", "out=5"], (),
     ERROR, "out is also given by --out new"),
    ("train --set a fractional timesteps", [*TRAIN, "--out", "new", "--set", "timesteps=1.5"],
     (), ERROR, "timesteps must be an integer >= 1, got 1.5"),
    ("train --set a boolean timesteps", [*TRAIN, "--out", "new", "--set", "timesteps=true"],
     (), ERROR, "timesteps must be an integer >= 1, got True"),
    ("train --set out a number", [*TRAIN, "--set", "out=5"], (), ERROR,
     "out (--out) must be a directory path, got 5"),
    ("train --set another algorithm", [*TRAIN, "--out", "new", "--set", "algorithm=a2c"], (),
     ERROR, "algorithm 'a2c' differs from the command's, coordpf train ppo"),
    ("train --set the other algorithm's section", [*TRAIN, "--out", "new", "--set",
                                                   "sac.learning_rate=0.1"], (), ERROR,
     "section 'sac' configures coordpf train sac"),
    ("train residual.* without a residual", [*TRAIN, "--out", "new", "--set",
                                             "residual.scale=5"], (), ERROR,
     "residual.scale = 5 has no effect without a residual"),
    ("train --set NaN", [*TRAIN, "--out", "new", "--set", "ppo.learning_rate=NaN"], (), ERROR,
     "--set ppo.learning_rate=NaN: must be a finite number"),
    ("train --set nested too deeply", [*TRAIN, "--out", "new", "--set",
                                       "ppo.gamma=" + "[" * 100_000 + "]" * 100_000], (),
     ERROR, "--set ppo.gamma: the value is not a usable JSON value"),
    ("train --set a 5000-digit integer", [*TRAIN, "--out", "new", "--set", "seed=" + "7" * 5000],
     (), ERROR, "--set seed: the value is not a usable JSON value"),
    ("train device tpu", [*TRAIN, "--out", "new", "--set", "device=tpu"], (), ERROR,
     "device must be one of cpu, cuda, cuda:<index>, mps, auto; got 'tpu'"),
    ("train a rollout buffer beyond memory", [*TRAIN, "--out", "new", "--set",
                                              f"ppo.n_steps={10**15}"], (), ERROR,
     "more than this machine's memory"),
    ("train --out ''", [*TRAIN, "--out", ""], (), ERROR,
     "out (--out) must be a directory path, got ''"),
    ("train a curriculum of two layouts", ["train", "ppo", "--curriculum", "paper,paper_auv",
                                           "--out", "new"], (), ERROR,
     "'paper' observes the base fields only but 'paper_auv' observes the base fields + "
     "[r, sway, beta]"),
    ("train a curriculum of two equally wide layouts",
     ["train", "ppo", "--scenario", "paper_dynamic", "--curriculum",
      "paper_dynamic,paper_lossy", "--out", "new"], (), ERROR,
     "observes the base fields + [r] but 'paper_lossy' observes the base fields + [aoi]"),
    ("train a billion worlds", [*TRAIN, "--out", "new", "--n-worlds", "1000000000"], (), ERROR,
     "n_worlds (--n-worlds) must be an integer in [1, 100000]"),
    ("train a seed past 2**64", [*TRAIN, "--out", "new", "--seed", str(2**70)], (), ERROR,
     "seed (--seed) must be below 2**32"),
    ("train rllib unknown option", ["train", "rllib", "--out", "new", "--bogus"], (), ERROR,
     "unrecognized arguments: --bogus"),
    ("train rllib a seed past 2**32", ["train", "rllib", "--out", "new", "--seed",
                                       str(2**40)], (), ERROR, "seed (--seed) must be below"),
    ("train rllib into a non-empty folder", ["train", "rllib", "--out", "full"], (), ERROR,
     "is not empty"),
    ("train rllib --out ''", ["train", "rllib", "--out", ""], (), ERROR,
     "--out must be a directory path"),
    ("train rllib an unreachable Ray", ["train", "rllib", "--out", "new", "--ray-address",
                                        "127.0.0.1:1"], (), ERROR, "no Ray cluster answers"),
    ("train rllib without ray", ["train", "rllib", "--out", "new"], ("ray",), ERROR,
     'pip install "coordpf[ray]"'),
    ("bench --scenarios ''", ["bench", "--policy", "zero", "--scenarios", ""], (), ERROR,
     "--scenarios must name at least one scenario"),
    ("bench --ray an unreachable address", ["bench", "--policy", "zero", "--ray",
                                            "127.0.0.1:1"], (), ERROR, "no Ray cluster answers"),
    ("bench --ray not an address", ["bench", "--policy", "zero", "--ray", "somewhere"], (),
     ERROR, "--ray must be local, auto or HOST:PORT"),
    ("eval an RLlib run without ray", ["eval", "--policy", "rllib_run"], ("ray",), ERROR,
     'pip install "coordpf[ray]"'),
    ("eval an RLlib run without stable-baselines3 (a [ray] install)",
     ["eval", "--policy", "rllib_run"], ("stable_baselines3", "ray"), ERROR,
     'needs the Python package \'ray\''),
    ("bench an RLlib run without stable-baselines3 (a [ray] install)",
     ["bench", "--policy", "rllib_run", "--no-figures"], ("stable_baselines3", "ray"), ERROR,
     'needs the Python package \'ray\''),
    ("version", ["--version"], (), FINE, ""),
    ("eval the shipped policy", ["eval", "--policy", "ppo", "--scenario", "line"], (), FINE, ""),
    ("eval a legacy folder with --trust", ["eval", "--policy", "legacy", "--trust"], (), FINE,
     ""),
]


@pytest.mark.parametrize("name, argv, blocked, expected, word", CATALOGUE,
                         ids=[c[0] for c in CATALOGUE])
def test_misuse(name: str, argv: list[str], blocked: tuple[str, ...], expected: str, word: str,
                ws: Path, monkeypatch: pytest.MonkeyPatch,
                capsys: pytest.CaptureFixture[str]) -> None:
    if "stable_baselines3" not in blocked and any(a in ("ppo", "sac", "legacy")
                                                  for a in argv[:3] + argv[2:4]):
        pytest.importorskip("stable_baselines3")
    if argv[:2] == ["train", "rllib"] and "ray" not in blocked:
        monkeypatch.setitem(sys.modules, "ray", None)  # never start a Ray in this catalogue
    for mod in blocked:
        monkeypatch.setitem(sys.modules, mod, None)  # its import now raises ImportError
    before = sorted(str(p.relative_to(ws)) for p in ws.rglob("*"))
    rc, raised = None, None
    try:
        rc = cli.main(argv)
    except BaseException as exc:  # noqa: B036 - any escape is classified
        raised = exc
    out = capsys.readouterr()
    assert classify(rc, out.err, raised) == expected, (rc, out.err, raised)
    assert word in out.err.replace(str(ws), "TMP")  # in the message, not in the path
    if expected == ERROR:  # nothing written before the error
        assert sorted(str(p.relative_to(ws)) for p in ws.rglob("*")) == before


def test_catalogue_counts() -> None:
    errors = sum(c[3] == ERROR for c in CATALOGUE)
    assert errors >= 21 and len(CATALOGUE) >= 21, errors


def test_debug_shows_the_traceback(ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match="no such file or directory"):
        cli.main(["--debug", "eval", "--policy", "nonsense"])
    with pytest.raises(ValueError, match="no such file or directory"):
        cli.main(["eval", "--policy", "nonsense", "--debug"])
    with pytest.raises(ModuleNotFoundError):
        sys.modules["matplotlib_missing_for_test"] = None  # type: ignore[assignment]
        try:
            from coordpf_env.commandline import run_command

            def body() -> int:
                import matplotlib_missing_for_test  # type: ignore[import-not-found]  # noqa: F401
                return 0
            run_command("x", body, True)
        finally:
            del sys.modules["matplotlib_missing_for_test"]


def test_every_policy_name_is_accepted_by_eval_and_bench(ws: Path) -> None:
    """One resolution (agents.policies): the names eval takes, bench takes, and back."""
    pytest.importorskip("stable_baselines3")
    import importlib.util

    from agents.policies import NAMED, load_policy
    from benchmarks import suite as bs

    for name in NAMED:
        if name == "mpc" and importlib.util.find_spec("casadi") is None:
            continue  # the [mpc] extra (tests/test_mpc.py runs it where it is installed)
        load_policy(name, "line")
        bs.check_spec(name)
    assert bs.resolve_spec("ppo") == str(bs.PRETRAINED)


def test_rollout_total_rounds_up_to_whole_rollouts() -> None:
    pytest.importorskip("stable_baselines3")
    from agents.train import rollout_total

    assert rollout_total(0, 1000, 192) == 1152 and rollout_total(0, 1152, 192) == 1152
    assert rollout_total(2112, 4000, 192) == 2112 + 10 * 192
    assert rollout_total(5000, 4000, 192) == 5000


def test_eval_runs_an_ideal_world_model_on_a_link_scenario(capsys) -> None:
    """The shipped PPO (base layout) on paper_lossy (+ aoi): fed its leading columns."""
    pytest.importorskip("stable_baselines3")
    assert cli.main(["eval", "--policy", "ppo", "--scenario", "paper_lossy",
                     "--episodes", "1"]) == 0
    assert "formation_rms" in capsys.readouterr().out


def test_set_and_flags_of_one_section() -> None:
    """``--residual lyapunov --set residual.scale=0.5`` sets two entries of one section
    (accepted); ``--set residual.policy=...`` beside ``--residual`` sets one twice."""
    from agents.train import load_config

    cfg = load_config("paper", None, ["residual.scale=0.5"], algorithm="sac",
                      residual={"policy": "lyapunov"})
    assert cfg["residual"]["policy"] == "lyapunov" and cfg["residual"]["scale"] == 0.5
    with pytest.raises(ValueError, match="residual is also given by --residual lyapunov"):
        load_config("paper", None, ["residual.policy=lyapunov"], algorithm="sac",
                    residual={"policy": "lyapunov"})


@pytest.mark.parametrize("module, extra", [("casadi", "mpc"), ("optuna", "tune"),
                                           ("stable_baselines3.common", "rl")])
def test_a_missing_extra_names_its_pip_install(module: str, extra: str) -> None:
    from coordpf_env.commandline import missing_extra_message

    assert missing_extra_message(module).endswith(f'pip install "coordpf[{extra}]"')
    assert missing_extra_message("nosuchpackage").endswith("pip install nosuchpackage")
