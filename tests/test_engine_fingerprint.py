"""The engine fingerprint covers every engine file, and numba's cache folder is keyed on it."""

import shutil
import tempfile
from pathlib import Path

import numba

import predrl.engine.model as model
from predrl.engine import fingerprint as F
from predrl.store import storage


def test_fingerprint_changes_with_the_bytes_of_any_engine_file_only(tmp_path):
    pkg = tmp_path / "predrl"
    shutil.copytree(F.PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    base = F.fingerprint(pkg)
    assert base == F.fingerprint(F.PACKAGE) == F.engine_fingerprint()
    assert base == storage.engine_fingerprint()  # what runs are stored with
    hashed = [p.relative_to(pkg).as_posix() for p in F.engine_files(pkg)]
    for name in ("engine/model.py", "engine/objective.py", "engine/linalg.py",
                 "engine/critic.py", "engine/actor.py", "engine/loop.py",
                 "engine/__init__.py", "engine/fingerprint.py", "agents/agent.py",
                 "agents/parts.py", "agents/spec.py", "episode.py"):
        assert name in hashed
    for name in hashed:
        f = pkg / name
        original = f.read_bytes()
        f.write_bytes(original.replace(b"\n", b"\n ", 1) if b"\n" in original else b" ")
        assert F.fingerprint(pkg) != base, name
        f.write_bytes(original)
        assert F.fingerprint(pkg) == base
    (pkg / "bench.py").write_bytes(b"# not engine code\n")
    assert F.fingerprint(pkg) == base
    (pkg / "engine" / "extra.py").write_bytes(b"X = 1\n")  # a new engine module counts too
    assert F.fingerprint(pkg) != base


def test_numba_cache_folder_is_named_by_the_fingerprint():
    fp = F.engine_fingerprint()
    assert Path(numba.config.CACHE_DIR).name == fp
    # a compiled engine function writes its cache there
    cache_path = Path(model.plant_step._cache._cache_path)
    assert Path(numba.config.CACHE_DIR) in cache_path.parents


def test_cache_folder_follows_the_environment_and_falls_back_when_unwritable(tmp_path,
                                                                              monkeypatch):
    monkeypatch.setenv(F.CACHE_ENV, str(tmp_path / "cache"))
    assert F.cache_dir("abc123") == tmp_path / "cache" / "abc123"
    assert (tmp_path / "cache" / "abc123").is_dir()
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    monkeypatch.setenv(F.CACHE_ENV, str(blocker / "below"))
    assert F.cache_dir("abc123") == Path(tempfile.gettempdir()) / "predrl-numba" / "abc123"
