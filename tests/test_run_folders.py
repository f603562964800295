"""Run folders: the pickle-free format, atomic states, resume, trust, and a catalogue of
damaged files classified as the fuzz run does (clear one-line error / accepted / bad)."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import VecNormalize  # noqa: E402

from agents import run_folder as rf  # noqa: E402
from agents.policies import PRETRAINED, TrainedPolicy, load_policy  # noqa: E402
from agents.vec_env import CoordPFVecEnv  # noqa: E402
from coordpf import cli  # noqa: E402
from coordpf_env.observation import observation_names  # noqa: E402
from coordpf_env.scenario import get_scenario  # noqa: E402

LEGACY = Path(__file__).with_name("data") / "ppo_v0_legacy"


class Payload:
    """A pickle whose loading runs code: it creates the file named by ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple:
        return (os.system, (f"touch {self.marker}",))


def _model(n_worlds: int = 1, net: tuple[int, ...] = (8, 8)) -> tuple[PPO, VecNormalize]:
    env = VecNormalize(CoordPFVecEnv(get_scenario("line"), n_worlds, False))
    env.obs_rms.mean = np.arange(10, dtype=np.float64)  # distinguishable statistics
    env.obs_rms.var = np.linspace(0.5, 3.0, 10)
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu",
                policy_kwargs={"net_arch": list(net), "log_std_init": -0.5})
    return model, env


@pytest.fixture(scope="module")
def template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder written by the format's own writer (no training: fast)."""
    run = tmp_path_factory.mktemp("runs") / "run"
    model, env = _model()
    model.num_timesteps = 96
    rf.save_model_state(run / rf.BEST_DIR, model, env, optimizer=False,
                        extra={"eval_formation_rms": 1.5},
                        observation_names=observation_names(get_scenario("line")))
    model.num_timesteps = 160
    rf.save_model_state(run / rf.MODEL_DIR, model, env, optimizer=True)
    rf.save_model_state(run / rf.CHECKPOINT_DIR / "step_128", model, env, optimizer=True)
    rf.write_json_atomic(run / rf.CONFIG_FILE, {"format": rf.FORMAT, "config": {"scenario":
                                                "line"}, "command": ["coordpf"]})
    return run


@pytest.fixture()
def run(template: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(template, dst)
    return dst


# --------------------------------------------------------------------------- format
def test_state_round_trip_matches_the_live_model_bit_for_bit(run: Path) -> None:
    model, env = _model()
    policy = load_policy(str(run / rf.MODEL_DIR), "line")
    assert isinstance(policy, TrainedPolicy) and policy.num_timesteps == 160
    obs = np.random.default_rng(1).normal(size=(64, 10)) * 5
    want = np.clip(model.predict(env.normalize_obs(obs.astype(np.float32)),
                                 deterministic=True)[0], -1, 1)
    assert np.array_equal(policy.predict(obs)[0], want)
    assert np.array_equal(policy.normalise(obs), env.normalize_obs(obs.astype(np.float32)))


def test_run_folder_uses_best_then_model(run: Path) -> None:
    assert Path(load_policy(str(run), "line").source).name == "best"  # type: ignore[attr-defined]
    shutil.rmtree(run / "best")
    assert Path(load_policy(str(run), "line").source).name == "model"  # type: ignore[attr-defined]


def test_save_state_is_atomic_and_replaces(run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A write that dies half way leaves the previous state complete and no partial one."""
    model, env = _model()
    model.num_timesteps = 999

    def boom(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", boom)
    with pytest.raises(OSError):
        rf.save_model_state(run / rf.BEST_DIR, model, env, optimizer=False)
    monkeypatch.undo()
    assert rf.read_state(run / rf.BEST_DIR).num_timesteps == 96  # the old one, intact
    rf.save_model_state(run / rf.BEST_DIR, model, env, optimizer=False)
    assert rf.read_state(run / rf.BEST_DIR).num_timesteps == 999
    assert sorted(p.name for p in run.iterdir() if p.name.startswith(".")) in ([], [
        p.name for p in run.iterdir() if p.name.startswith(".best.tmp")])


def test_newest_training_state_prefers_the_final_model_then_falls_back(run: Path) -> None:
    warnings: list[str] = []
    assert rf.newest_training_state(run, warnings.append).path.name == "model"
    (run / "model" / "policy.pt").write_bytes(b"")  # a torn final write
    state = rf.newest_training_state(run, warnings.append)
    assert state.path.name == "step_128" and state.optimizer is not None
    assert len(warnings) == 1 and "model/policy.pt" in warnings[0]
    (run / "checkpoints" / "step_128" / "policy.pt").unlink()  # the gap between two writes
    with pytest.raises(rf.RunFolderError, match="no readable training state"):
        rf.newest_training_state(run, warnings.append)


def test_shipped_policy_equals_the_legacy_load() -> None:
    """agents/convert_legacy.py's output acts exactly like SB3's unpickled originals."""
    new = load_policy("ppo", "paper")
    old = load_policy(str(LEGACY), "paper", trust=True)
    assert isinstance(new, TrainedPolicy) and isinstance(old, TrainedPolicy)
    assert new.num_timesteps == old.num_timesteps == 4_520_256
    scale = np.array([20, 20, 1, 50, 1, 0.05, 0.005, 30, 1, 10])
    obs = np.random.default_rng(0).normal(size=(512, 10)) * scale
    # the reference: SB3's own objects, unpickled, without coordpf's loaders
    model = PPO.load(LEGACY / "best_model.zip", device="cpu")
    with open(LEGACY / "best_model_vecnormalize.pkl", "rb") as fh:
        vn = pickle.load(fh)
    seen = vn.normalize_obs(obs.astype(np.float32))
    want = np.clip(model.predict(seen, deterministic=True)[0], -1.0, 1.0)
    assert np.array_equal(new.normalise(obs), seen)
    assert np.array_equal(new.predict(obs)[0], want)
    assert np.array_equal(old.predict(obs)[0], want)
    assert not list(PRETRAINED.rglob("*.pkl")) and not list(PRETRAINED.rglob("*.zip"))


def test_convert_legacy_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from agents import convert_legacy

    assert convert_legacy.main([str(LEGACY), str(tmp_path / "c")]) == 2
    assert "--trust" in capsys.readouterr().err
    assert convert_legacy.main([str(LEGACY), str(tmp_path / "c"), "--trust"]) == 0
    a = load_policy(str(tmp_path / "c"), "line")
    obs = np.random.default_rng(2).normal(size=(32, 10))
    assert np.array_equal(a.predict(obs)[0], load_policy("ppo", "line").predict(obs)[0])


# --------------------------------------------------------------------------- damage catalogue
def _rehash(state: Path) -> None:
    """Update state.json's sha256 entries and its own digest (so deeper checks than the
    hashes are exercised)."""
    meta = json.loads((state / rf.STATE_FILE).read_text())
    meta["files"] = {f: hashlib.sha256((state / f).read_bytes()).hexdigest()
                     for f in meta["files"] if (state / f).is_file()} | {
        f: "0" * 64 for f in meta["files"] if not (state / f).is_file()}
    meta[rf.SELF_DIGEST] = rf.state_digest(meta)
    (state / rf.STATE_FILE).write_text(json.dumps(meta))


def _edit_meta(edit: Callable[[dict], None], redigest: bool = True) -> Callable[[Path], None]:
    """Edit best/state.json; ``redigest``: update its own digest too (deeper checks)."""
    def damage(run: Path) -> None:
        f = run / "best" / rf.STATE_FILE
        meta = json.loads(f.read_text())
        edit(meta)
        if redigest:
            meta[rf.SELF_DIGEST] = rf.state_digest(meta)
        f.write_text(json.dumps(meta))
    return damage


def _edit_norm(edit: Callable[[dict], None]) -> Callable[[Path], None]:
    def damage(run: Path) -> None:
        f = run / "best" / rf.NORMALIZER_FILE
        doc = json.loads(f.read_text())
        edit(doc)
        f.write_text(json.dumps(doc))
        _rehash(run / "best")
    return damage


def _write(name: str, data: bytes, rehash: bool = False) -> Callable[[Path], None]:
    def damage(run: Path) -> None:
        (run / "best" / name).write_bytes(data)
        if rehash:
            _rehash(run / "best")
    return damage


def _truncate(name: str, rehash: bool = False) -> Callable[[Path], None]:
    def damage(run: Path) -> None:
        f = run / "best" / name
        f.write_bytes(f.read_bytes()[: max(1, f.stat().st_size // 2)])
        if rehash:
            _rehash(run / "best")
    return damage


def _unlink(name: str) -> Callable[[Path], None]:
    return lambda run: (run / "best" / name).unlink()


def _wrong_weights(run: Path) -> None:
    model, _ = _model(net=(16,))
    torch.save(model.policy.state_dict(), run / "best" / rf.WEIGHTS_FILE)
    _rehash(run / "best")


def _pickled_weights(run: Path) -> None:
    torch.save({"x": Payload(run.parent / "PWNED")}, run / "best" / rf.WEIGHTS_FILE)
    _rehash(run / "best")


def _legacy(run: Path, pkl: Callable[[Path], None] | None = None) -> None:
    shutil.rmtree(run)
    shutil.copytree(LEGACY, run)
    if pkl is not None:
        pkl(run / "best_model_vecnormalize.pkl")


def _legacy_wrong_obs(f: Path) -> None:
    with open(f, "rb") as fh:
        vn = pickle.load(fh)
    vn.obs_rms.mean, vn.obs_rms.var = np.zeros(7), np.ones(7)
    # what __getstate__ drops (absent once unpickled)
    vn.venv, vn.class_attributes, vn.returns = None, {}, np.zeros(1)
    with open(f, "wb") as fh:
        pickle.dump(vn, fh)


def _crafted_pickle(f: Path) -> None:
    with open(f, "wb") as fh:
        pickle.dump(Payload(f.parent.parent / "PWNED"), fh)


ERROR, FINE = "clear error", "accepted and fine"
#: (name, damage, extra eval args, expected class, a word the error must contain)
CATALOGUE: list[tuple[str, Callable[[Path], None], list[str], str, str]] = [
    ("weights truncated", _truncate(rf.WEIGHTS_FILE), [], ERROR, "damaged"),
    ("weights truncated, hash updated", _truncate(rf.WEIGHTS_FILE, True), [], ERROR,
     "not a readable weights file"),
    ("weights empty", _write(rf.WEIGHTS_FILE, b""), [], ERROR, "damaged"),
    ("weights empty, hash updated", _write(rf.WEIGHTS_FILE, b"", True), [], ERROR, "weights"),
    ("weights garbage, hash updated", _write(rf.WEIGHTS_FILE, os.urandom(4000), True), [],
     ERROR, "weights"),
    ("weights of another architecture", _wrong_weights, [], ERROR, "do not fit"),
    ("weights file a crafted pickle", _pickled_weights, [], ERROR, "weights"),
    ("weights missing", _unlink(rf.WEIGHTS_FILE), [], ERROR, "missing"),
    ("state.json truncated", _truncate(rf.STATE_FILE), [], ERROR, "not readable JSON"),
    ("state.json empty", _write(rf.STATE_FILE, b""), [], ERROR, "not readable JSON"),
    ("state.json garbage", _write(rf.STATE_FILE, b"\x00\xff garbage"), [], ERROR, "state file"),
    ("state.json a list", _write(rf.STATE_FILE, b"[1, 2]"), [], ERROR, "JSON object"),
    ("state.json without num_timesteps", _edit_meta(lambda m: m.pop("num_timesteps")), [],
     ERROR, "num_timesteps"),
    ("state.json of another format", _edit_meta(lambda m: m.update(format="sb3")), [], ERROR,
     "format"),
    ("state.json observation space of 7", _edit_meta(lambda m: m["observation_space"].update(
        low=[0.0] * 7, high=[1.0] * 7)), [], ERROR, "obs_rms"),
    ("state.json without policy_kwargs", _edit_meta(lambda m: m.pop("policy_kwargs")), [],
     ERROR, "policy_kwargs"),
    ("state.json unknown policy kwarg", _edit_meta(lambda m: m["policy_kwargs"].update(
        width=3)), [], ERROR, "cannot build the policy"),
    ("state.json normaliser flag contradicts files", _edit_meta(
        lambda m: m.update(normalizer=False)), [], ERROR, "normalizer"),
    ("state.json missing", _unlink(rf.STATE_FILE), [], FINE, ""),  # best/ absent: model/ used
    ("state.json step count edited", _edit_meta(lambda m: m.update(num_timesteps=7), False),
     [], ERROR, "has been edited"),
    ("state.json layout edited", _edit_meta(
        lambda m: m["observation_names"].__setitem__(9, "aoi"), False), [], ERROR,
     "has been edited"),
    ("state.json layout of another scenario", _edit_meta(
        lambda m: m["observation_names"].__setitem__(9, "aoi")), [], ERROR,
     "column 9 is 'aoi' for the model, 'v_d_dot' in the scenario"),
    ("state.json huge integer", _write(rf.STATE_FILE, b'{"num_timesteps": ' + b"9" * 5000
                                       + b"}"), [], ERROR, "not readable JSON"),
    ("state.json nested too deeply", _write(rf.STATE_FILE, b"[" * 100_000 + b"]" * 100_000),
     [], ERROR, "not readable JSON"),
    ("normaliser zero variance without epsilon", _edit_norm(lambda d: (
        d["obs_rms"].update(var=[0.0] * 10), d.update(epsilon=0.0))), [], ERROR,
     "epsilon must be > 0"),
    ("normaliser truncated", _truncate(rf.NORMALIZER_FILE), [], ERROR, "damaged"),
    ("normaliser truncated, hash updated", _truncate(rf.NORMALIZER_FILE, True), [], ERROR,
     "not readable JSON"),
    ("normaliser empty, hash updated", _write(rf.NORMALIZER_FILE, b"", True), [], ERROR,
     "not readable JSON"),
    ("normaliser garbage, hash updated", _write(rf.NORMALIZER_FILE, b"{]", True), [], ERROR,
     "not readable JSON"),
    ("normaliser without obs_rms", _edit_norm(lambda d: d.pop("obs_rms")), [], ERROR,
     "obs_rms"),
    ("normaliser of 7 observations", _edit_norm(lambda d: d["obs_rms"].update(
        mean=[0.0] * 7, var=[1.0] * 7)), [], ERROR, "10 finite numbers"),
    ("normaliser negative variance", _edit_norm(lambda d: d["obs_rms"].update(
        var=[-1.0] * 10)), [], ERROR, "var must be >= 0"),
    ("normaliser NaN mean", _edit_norm(lambda d: d["obs_rms"].update(
        mean=[float("nan")] * 10)), [], ERROR, "finite"),
    ("normaliser without clip_obs", _edit_norm(lambda d: d.pop("clip_obs")), [], ERROR,
     "clip_obs"),
    ("normaliser missing", _unlink(rf.NORMALIZER_FILE), [], ERROR, "missing"),
    ("best and model missing", lambda r: [shutil.rmtree(r / "best"), shutil.rmtree(r / "model")],
     [], ERROR, "no PPO model"),
    ("config.json garbage (eval needs none)", lambda r: (r / "config.json").write_text("{"),
     [], FINE, ""),
    ("empty folder", lambda r: [shutil.rmtree(r), r.mkdir()], [], ERROR, "no PPO model"),
    ("a text file as policy", lambda r: [shutil.rmtree(r), r.write_text("hi")], [], ERROR,
     "no PPO model"),
    ("legacy folder without --trust", _legacy, [], ERROR, "--trust"),
    ("legacy folder with a crafted pickle, no --trust",
     lambda r: _legacy(r, _crafted_pickle), [], ERROR, "--trust"),
    ("legacy normaliser missing, --trust", lambda r: _legacy(r, Path.unlink), ["--trust"],
     ERROR, "no normalisation file"),
    ("legacy normaliser empty, --trust", lambda r: _legacy(r, lambda f: f.write_bytes(b"")),
     ["--trust"], ERROR, "not readable"),
    ("legacy normaliser truncated, --trust", lambda r: _legacy(
        r, lambda f: f.write_bytes(f.read_bytes()[:100])), ["--trust"], ERROR, "not readable"),
    ("legacy normaliser of 7 observations, --trust", lambda r: _legacy(r, _legacy_wrong_obs),
     ["--trust"], ERROR, "7 observation entries"),
    ("legacy model truncated, --trust", lambda r: [_legacy(r), (r / "best_model.zip").write_bytes(
        (r / "best_model.zip").read_bytes()[:5000])], ["--trust"], ERROR, "not readable"),
    ("legacy folder, --trust", _legacy, ["--trust"], FINE, ""),
    ("new folder with --trust (unused)", lambda r: None, ["--trust"], FINE, ""),
]


@pytest.fixture()
def short_line(monkeypatch: pytest.MonkeyPatch) -> None:
    """Evaluations on a 2 s line episode (the catalogue is about loading, not driving)."""
    import dataclasses

    from agents import evaluate
    from coordpf_env.scenario import SCENARIOS

    short = dataclasses.replace(SCENARIOS["line"], horizon=2.0)
    monkeypatch.setattr(evaluate, "get_scenario", lambda name: short)


def classify(rc: int | None, err: str, raised: BaseException | None) -> str:
    """The fuzz run's classes: a clear one-line error with exit 2, accepted and fine, bad."""
    if raised is not None:
        return "bad"
    lines = [ln for ln in err.splitlines() if ln.strip() and "warning:" not in ln]
    if rc == 0:
        return FINE
    if rc == 2 and len(lines) == 1 and "Traceback" not in err:
        return ERROR
    return "bad"


@pytest.mark.parametrize("name, damage, extra, expected, word", CATALOGUE,
                         ids=[c[0] for c in CATALOGUE])
def test_damaged_run_folder(name: str, damage: Callable[[Path], None], extra: list[str],
                            expected: str, word: str, run: Path, short_line: None,
                            capsys: pytest.CaptureFixture[str]) -> None:
    damage(run)
    capsys.readouterr()
    rc, raised = None, None
    try:
        rc = cli.main(["eval", "--policy", str(run), "--scenario", "line", "--episodes", "1",
                       *extra])
    except BaseException as exc:  # noqa: B036 - any escape is the "bad" class
        raised = exc
    out = capsys.readouterr()
    assert classify(rc, out.err, raised) == expected, (name, rc, out.err, raised)
    assert word in out.err.replace(str(run.parent), "TMP"), out.err  # not in the path
    assert not (run.parent / "PWNED").exists(), "a crafted pickle ran"
    if expected == FINE:
        assert "loaded" in out.out and "training steps" in out.out


def _config(doc: object) -> Callable[[Path], None]:
    return lambda run: (run / rf.CONFIG_FILE).write_text(
        doc if isinstance(doc, str) else json.dumps(doc))


#: damaged folders given to ``coordpf train ppo --resume`` (all refused before any training)
RESUME_CATALOGUE: list[tuple[str, Callable[[Path], None], str]] = [
    ("config.json without its 'config' key", _config({"command": ["coordpf"]}), "'config'"),
    ("config.json empty", _config(""), "not readable JSON"),
    ("config.json truncated", _config('{"config": {"scen'), "not readable JSON"),
    ("config.json a list", _config([1]), "'config'"),
    ("config.json missing", lambda r: (r / rf.CONFIG_FILE).unlink(), "--resume needs"),
    ("config.json with a bad value", _config({"config": {"scenario": "line", "seed": -1}}),
     "seed must be"),
    ("config.json with an unknown key", _config({"config": {"scenario": "line", "nworlds": 3}}),
     "unknown config key"),
    ("config.json with a misspelt PPO key", _config(
        {"config": {"scenario": "line", "ppo": {"learnin_rate": 1e-3}}}), "learning_rate"),
    ("every training state damaged", lambda r: [
        (r / "model" / "policy.pt").write_bytes(b""),
        (r / "checkpoints" / "step_128" / "state.json").write_text("{")],
     "no readable training state"),
    ("no training state at all", lambda r: [shutil.rmtree(r / "model"),
                                            shutil.rmtree(r / "checkpoints")],
     "no training state"),
    ("a legacy folder with its config", lambda r: [_legacy(r), _config(
        {"config": {"scenario": "line"}})(r)], "cannot be resumed"),
]


@pytest.mark.parametrize("name, damage, word", RESUME_CATALOGUE,
                         ids=[c[0] for c in RESUME_CATALOGUE])
def test_damaged_run_folder_on_resume(name: str, damage: Callable[[Path], None], word: str,
                                      run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    damage(run)
    before = {p: p.stat().st_mtime_ns for p in run.rglob("*")}
    rc, raised = None, None
    try:
        rc = cli.main(["train", "ppo", "--out", str(run), "--resume"])
    except BaseException as exc:  # noqa: B036
        raised = exc
    err = capsys.readouterr().err
    assert classify(rc, err, raised) == ERROR, (name, rc, err, raised)
    assert word in err.replace(str(run.parent), "TMP")
    assert {p: p.stat().st_mtime_ns for p in run.rglob("*")} == before  # nothing written


def test_stale_temporary_states_are_ignored(run: Path) -> None:
    """A crash between mkdir and rename leaves ``.step_N.tmp-PID``: never a candidate."""
    (run / "checkpoints" / ".step_999.tmp-1").mkdir()
    (run / "checkpoints" / ".step_999.tmp-1" / "policy.pt").write_bytes(b"half")
    assert [s for s, _ in rf.checkpoints(run)] == [128]
    assert rf.newest_training_state(run).path.name == "model"


def test_catalogue_size_and_counts() -> None:
    counts = {ERROR: 0, FINE: 0}
    for c in CATALOGUE:
        counts[c[3]] += 1
    counts[ERROR] += len(RESUME_CATALOGUE)
    assert len(CATALOGUE) + len(RESUME_CATALOGUE) >= 27 and counts[ERROR] >= 27, counts
