"""The wheel is the repository's code and every data file the code reads.

The fast test matches ``pyproject.toml``'s package-data globs against the tracked files
of the packages (``git ls-files``); the slow one builds the wheel from a copy of the
tracked files and checks its file list. Both need the checkout (``tests/sources.py``).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.sources import repo_file

tomllib = pytest.importorskip("tomllib")  # Python 3.11+


def _config() -> dict:
    return tomllib.loads(repo_file("pyproject.toml").read_text())


def _tracked() -> list[str]:
    root = repo_file()
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("needs git and the repository's history (git ls-files)")
    out = subprocess.run(["git", "ls-files", "-z"], cwd=root, capture_output=True,
                         check=True)
    return [f for f in out.stdout.decode().split("\0") if f]


def _packages(cfg: dict) -> list[str]:
    """Top-level package folders of [tool.setuptools.packages.find] ``include``."""
    include = cfg["tool"]["setuptools"]["packages"]["find"]["include"]
    root = repo_file()
    names = {p.rstrip("*") for p in include}
    return sorted(n for n in names if (root / n / "__init__.py").is_file())


def _glob_re(pattern: str) -> re.Pattern[str]:
    """setuptools' package-data glob as a regex: ``**/`` any folders, ``*`` within one."""
    out = ""
    i = 0
    while i < len(pattern):
        if pattern.startswith("**/", i):
            out, i = out + "(?:[^/]+/)*", i + 3
        elif pattern[i] == "*":
            out, i = out + "[^/]*", i + 1
        else:
            out, i = out + re.escape(pattern[i]), i + 1
    return re.compile(out)


def _data_files(cfg: dict) -> dict[str, list[str]]:
    """package -> its tracked non-Python files (paths inside the package)."""
    tracked = _tracked()
    return {pkg: [f[len(pkg) + 1:] for f in tracked
                  if f.startswith(pkg + "/") and not f.endswith(".py")]
            for pkg in _packages(cfg)}


def test_package_data_globs_cover_every_tracked_data_file() -> None:
    cfg = _config()
    globs = cfg["tool"]["setuptools"]["package-data"]
    missing = []
    for pkg, files in _data_files(cfg).items():
        patterns = [_glob_re(g) for g in globs.get(pkg, [])]
        missing += [f"{pkg}/{f}" for f in files if not any(p.fullmatch(f) for p in patterns)]
    assert not missing, f"tracked data files no package-data glob ships: {missing}"
    data = _data_files(cfg)["agents"]
    for needed in ("configs/default.json", "configs/algo/ppo.json", "configs/algo/sac.json",
                   "configs/recipes/v1.json", "pretrained/ppo_v0/best/state.json"):
        assert needed in data  # the files the code opens by name are tracked


def test_the_globs_check_can_fail() -> None:
    assert _glob_re("configs/*.json").fullmatch("configs/default.json")
    assert not _glob_re("configs/*.json").fullmatch("configs/algo/sac.json")
    assert _glob_re("pretrained/**/*").fullmatch("pretrained/a/best/state.json")


def test_every_config_the_trainer_names_exists() -> None:
    from agents import train

    for name in train.PRESET_CONFIGS:
        assert (train.CONFIG_DIR / f"{name}.json").is_file(), name
    for name in train.SB3_ALGORITHMS:
        assert (train.ALGO_CONFIG_DIR / f"{name}.json").is_file(), name
    own = {p.stem for p in train.CONFIG_DIR.glob("*.json")} - {"default"}
    assert own == set(train.PRESET_CONFIGS)  # no overlay file the trainer ignores


@pytest.mark.slow
def test_built_wheel_holds_every_tracked_package_file(tmp_path: Path) -> None:
    build = pytest.importorskip("build")
    if not hasattr(build, "ProjectBuilder"):  # e.g. a checkout's build/ folder on sys.path
        pytest.skip("the 'build' package (python -m build, the [dev] extra) is not installed")
    setuptools = pytest.importorskip("setuptools")
    if int(setuptools.__version__.split(".")[0]) < 77:
        pytest.skip(f"building without isolation needs setuptools >= 77 ([build-system]), "
                    f"this environment has {setuptools.__version__}")
    src = tmp_path / "src"
    for f in _tracked():
        (src / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(repo_file(f), src / f)
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir",
                    str(tmp_path / "dist"), str(src)], check=True, capture_output=True,
                   timeout=600)
    wheel = next((tmp_path / "dist").glob("coordpf-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    cfg = _config()
    expected = {f for f in _tracked() for pkg in _packages(cfg) if f.startswith(pkg + "/")}
    assert expected <= names, sorted(expected - names)
    assert not [n for n in names if n.startswith(("tests/", "tools/", "docs/"))]
