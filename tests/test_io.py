"""The atomic writers of quadid.io: permissions, refused targets, symbolic links, and no
temporary file left behind on any failure."""

import json
import os
import stat

import numpy as np
import pytest

import quadid as qi
from quadid import io as qio
from quadid.errors import PathError


@pytest.fixture
def model():
    rng = np.random.default_rng(1)
    u = np.sign(rng.standard_normal(400))
    y = np.zeros(400)
    for t in range(1, 400):
        y[t] = 0.7 * y[t - 1] + u[t - 1] + 0.01 * rng.standard_normal()
    return qi.arx(qi.IdData(y, u, 0.01), 1, 1, 1)


def _leftovers(folder):
    return sorted(p for p in os.listdir(folder) if p.endswith(".tmp"))


@pytest.mark.parametrize("umask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_files_honour_the_umask(tmp_path, model, umask, expected):
    old = os.umask(umask)
    try:
        qi.save(model, tmp_path / "m.json")
        qio.write_text_atomic(tmp_path / "t.txt", "x")
        qio.write_csv_atomic(tmp_path / "c.csv", ["a"], [[1]])
        # The reference: what a plain open() gives under the same umask.
        with open(tmp_path / "plain", "w") as f:
            f.write("x")
    finally:
        os.umask(old)
    for name in ("m.json", "t.txt", "c.csv", "plain"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == expected, name


def test_replaced_file_keeps_its_mode(tmp_path, model):
    p = tmp_path / "m.json"
    p.write_text("{}")
    os.chmod(p, 0o640)
    qi.save(model, p)
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o640
    assert qi.load(p).params.tolist() == model.params.tolist()


@pytest.mark.parametrize("target", ["/dev/null", "dir", "fifo"])
def test_non_regular_targets_are_refused_untouched(tmp_path, model, target):
    if target == "dir":
        target = str(tmp_path / "d")
        os.mkdir(target)
    elif target == "fifo":
        target = str(tmp_path / "f")
        os.mkfifo(target)
    before = os.stat(target)
    with pytest.raises(PathError) as ei:
        qi.save(model, target)
    assert isinstance(ei.value, OSError) and isinstance(ei.value, qi.InvalidParameterError)
    assert repr(target) in str(ei.value) and "regular files only" in str(ei.value)
    after = os.stat(target)
    assert stat.S_IFMT(after.st_mode) == stat.S_IFMT(before.st_mode) and after.st_ino == before.st_ino
    assert _leftovers(tmp_path) == [] and _leftovers(os.path.dirname(target) or ".") == []


def test_symlinks_are_followed_to_regular_files_and_refused_to_devices(tmp_path, model):
    real = tmp_path / "real.json"
    real.write_text("{}")
    link = tmp_path / "link.json"
    os.symlink(real, link)
    qi.save(model, link)
    assert os.path.islink(link) and os.readlink(link) == str(real)
    assert json.loads(real.read_text())["kind"] == "poly_model"
    dangling = tmp_path / "dangling.json"
    os.symlink(tmp_path / "new.json", dangling)
    qi.save(model, dangling)
    assert os.path.islink(dangling) and (tmp_path / "new.json").is_file()
    to_null = tmp_path / "null.json"
    os.symlink("/dev/null", to_null)
    with pytest.raises(PathError, match="character device"):
        qi.save(model, to_null)
    assert os.path.islink(to_null) and stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("bad", ["", "   ", "a\x00b", 3, None, b"m.json"])
def test_bad_path_arguments_are_named(model, bad):
    with pytest.raises(PathError, match="path = "):
        qi.save(model, bad)
    with pytest.raises(PathError, match="path = "):
        qi.load(bad)


def test_load_refuses_missing_and_non_regular(tmp_path):
    with pytest.raises(PathError, match="no such file") as ei:
        qi.load(tmp_path / "missing.json")
    assert isinstance(ei.value, OSError)
    with pytest.raises(PathError, match="a directory"):
        qi.load(tmp_path)
    with pytest.raises(PathError, match="character device"):
        qi.load("/dev/null")


@pytest.mark.parametrize("stage", ["write", "fsync", "replace"])
def test_failure_midway_leaves_the_old_file_and_no_temporary(tmp_path, model, monkeypatch, stage):
    p = tmp_path / "m.json"
    p.write_text("old")

    class Boom(OSError):
        pass

    def boom(*a, **k):
        raise Boom(28, "No space left on device")

    if stage == "write":
        # A file that writes half of the text, then fails as a full disk would.
        real_fdopen = os.fdopen

        class Failing:
            def __init__(self, f):
                self.f = f

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                self.f.close()
                return False

            def write(self, text):
                self.f.write(text[: len(text) // 2])
                self.f.flush()
                raise Boom(28, "No space left on device")

            def fileno(self):
                return self.f.fileno()

        monkeypatch.setattr(qio.os, "fdopen", lambda fd, *a, **k: Failing(real_fdopen(fd, *a, **k)))
    elif stage == "fsync":
        monkeypatch.setattr(qio.os, "fsync", boom)
    else:
        monkeypatch.setattr(qio.os, "replace", boom)
    with pytest.raises(Boom):
        qi.save(model, p)
    monkeypatch.undo()
    assert p.read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_payload_that_is_not_json_is_typed_and_writes_nothing(tmp_path):
    with pytest.raises(qi.InvalidParameterError, match="payload"):
        qio.write_json_atomic(tmp_path / "x.json", {"schema": "quadid/1", "kind": "x", "v": object()})
    assert os.listdir(tmp_path) == []


def test_module_namespace():
    assert set(dir(qio)) == set(qio.__all__)
    assert "write_text_atomic" in qio.__all__ and "os" not in dir(qio)
