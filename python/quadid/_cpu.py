"""Import-time check that this CPU runs the compiled kernels.

x86-64 builds of ``quadid._core`` target x86-64-v3 (see ``.cargo/config.toml``); on a CPU
without those instructions the first kernel would stop the interpreter with an illegal
instruction. Checking the CPU's flags first turns that into an ImportError that says what is
missing and how to build for the machine instead.
"""

from __future__ import annotations

import os
import platform

# x86-64-v3 as /proc/cpuinfo names its parts ("abm" carries LZCNT).
REQUIRED_X86_64 = ("avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave")


def missing_features(cpuinfo: str) -> list:
    """Features of x86-64-v3 absent from the first ``flags`` line of ``cpuinfo`` text."""
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "flags":
            flags = set(value.split())
            return [f for f in REQUIRED_X86_64 if f not in flags]
    return []


def check(machine: str | None = None, cpuinfo_path: str = "/proc/cpuinfo") -> None:
    """Raises ImportError when an x86-64 Linux CPU lacks part of x86-64-v3.

    Skipped with ``QUADID_CPU_CHECK=0`` (for a build made with other RUSTFLAGS), on other
    architectures and where the CPU cannot be inspected."""
    if os.environ.get("QUADID_CPU_CHECK", "1") == "0":
        return
    machine = (machine or platform.machine()).lower()
    if machine not in ("x86_64", "amd64"):
        return
    try:
        with open(cpuinfo_path, encoding="utf-8", errors="replace") as f:
            text = f.read()
    except OSError:
        return
    missing = missing_features(text)
    if missing:
        raise ImportError(
            "quadid's compiled kernels need an x86-64-v3 CPU (AVX2, FMA; Intel Haswell or AMD Excavator "
            f"and later); this CPU lacks: {', '.join(missing)}. Build for it from source with "
            "RUSTFLAGS='-C target-cpu=native' pip install . and import with QUADID_CPU_CHECK=0."
        )
