"""The import-time CPU check (quadid._cpu) on synthetic /proc/cpuinfo texts."""

import pytest

from quadid import _cpu

V3 = "avx avx2 bmi1 bmi2 f16c fma abm movbe xsave"


def _info(tmp_path, flags):
    p = tmp_path / "cpuinfo"
    p.write_text(f"processor\t: 0\nmodel name\t: test\nflags\t\t: fpu sse sse2 {flags}\n\nprocessor\t: 1\nflags\t\t: fpu\n")
    return str(p)


def test_full_v3_cpu_passes(tmp_path, monkeypatch):
    monkeypatch.delenv("QUADID_CPU_CHECK", raising=False)
    _cpu.check("x86_64", _info(tmp_path, V3))


def test_missing_features_are_named(tmp_path, monkeypatch):
    monkeypatch.delenv("QUADID_CPU_CHECK", raising=False)
    # A Sandy Bridge: AVX but no AVX2, FMA, BMI or MOVBE. Only the first flags line counts.
    path = _info(tmp_path, "avx xsave")
    with pytest.raises(ImportError) as e:
        _cpu.check("x86_64", path)
    msg = str(e.value)
    for f in ("avx2", "fma", "bmi2", "movbe"):
        assert f in msg
    assert "QUADID_CPU_CHECK=0" in msg
    assert _cpu.missing_features(open(path).read()) == ["avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe"]


def test_skipped_when_asked_elsewhere_or_unreadable(tmp_path, monkeypatch):
    old = _info(tmp_path, "")
    monkeypatch.setenv("QUADID_CPU_CHECK", "0")
    _cpu.check("x86_64", old)
    monkeypatch.delenv("QUADID_CPU_CHECK")
    _cpu.check("aarch64", old)
    _cpu.check("x86_64", str(tmp_path / "absent"))
    assert _cpu.missing_features("no flags here") == []


def test_this_machine_runs_the_build():
    # The suite is running, so the kernels work here; the check must agree.
    _cpu.check()
