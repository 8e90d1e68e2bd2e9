"""The package's surface: one name per capability at every layer, a clean namespace."""

import re
from pathlib import Path

import quadid as qi

ROOT = Path(__file__).resolve().parents[1]
# Foundations of the Rust core that have no Python module of their own, with the reason.
RUST_ONLY = {"error", "linalg", "stats"}
# Binding-layer helpers that are not capabilities.
BINDING_HELPERS = {"lib", "convert", "errors"}
# Python-only modules (orchestration over several capabilities, or reading a third-party format).
PYTHON_ONLY = {"px4", "plot", "report", "reproduce"}


def rust_modules():
    lib = (ROOT / "crates" / "quadcore" / "src" / "lib.rs").read_text()
    return set(re.findall(r"^pub mod (\w+);", lib, re.M))


def test_each_capability_has_one_name_in_all_three_layers():
    core = rust_modules() - RUST_ONLY
    bindings = {p.stem for p in (ROOT / "crates" / "quadpy" / "src").glob("*.rs")} - BINDING_HELPERS
    python = {n for n in qi.__all__ if hasattr(qi, n) and type(getattr(qi, n)).__name__ == "module"} - {"errors"} - PYTHON_ONLY
    assert core == bindings == python, (core, bindings, python)
    for name in core:
        assert getattr(qi, name).__name__ == f"quadid.{name}"


def test_crate_documentation_lists_every_module():
    lib = (ROOT / "crates" / "quadcore" / "src" / "lib.rs").read_text()
    doc = "\n".join(line for line in lib.splitlines() if line.startswith("//!"))
    for name in rust_modules():
        assert f"[`{name}`]" in doc, name


def test_each_rust_module_says_what_it_owns():
    for name in rust_modules():
        src = ROOT / "crates" / "quadcore" / "src" / name
        path = src / "mod.rs" if src.is_dir() else src.with_suffix(".rs")
        head = " ".join(line[3:].strip() for line in path.read_text().splitlines()[:40] if line.startswith("//!"))
        assert "Owns:" in head and "Leaves to others:" in head, name


def test_namespace_is_the_public_surface():
    names = dir(qi)
    for leaked in ("np", "annotations", "argparse", "_importlib"):
        assert leaked not in names
    for n in qi.__all__:
        assert hasattr(qi, n), n


def test_importing_the_demo_module_keeps_qi_demo_callable():
    import quadid._demo  # noqa: F401

    assert callable(qi.demo)
    assert qi.demo.__module__ == "quadid"


def test_typed_package_markers_are_shipped():
    pkg = Path(qi.__file__).parent
    assert (pkg / "py.typed").is_file()
    assert (pkg / "_core.pyi").is_file()
