"""jerkplan's native code as a whole: every library builds and loads where a C compiler exists,
the install step builds them, and a damaged library is detected and rebuilt, never loaded.

The damage tests run the solvers in a fresh interpreter: before the checksums a truncated
library killed the process with SIGBUS, and pytest with it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from problems import native, native_api
from problems.errors import UnknownNameError

ROOT = Path(__file__).resolve().parents[1]
NAMES = sorted(native_api.LIBRARIES)
NO_COMPILER = pytest.mark.skipif(native.compiler() is None, reason="no C compiler on this machine")

# Solves a small problem with an obstacle through every library (the LP through banded_simplex
# and both filter kernels, the QP through banded_ipm) and prints the results and where each
# library came from.
_PROBE = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    from problems import native
    if len(sys.argv) > 1:
        native.INSTALLED_DIR = Path(sys.argv[1])
    from formulations import solve
    from problems import Obstacle, Problem
    p = Problem.uniform(0.25, 41, v_max=3.0, a_min=-1.0, a_max=1.0, j_min=-0.8, j_max=0.8, v0=1.0,
                        obstacles=(Obstacle(s_in=6.0, t_in=1.0, t_out=4.0, v=1.0),))
    out = {"origin": {}}
    for formulation, solver in (("lp", "banded_simplex"), ("qp", "banded_ipm")):
        # the paper's obstacle model: its filter is the C obstacle kernel (the safe model's is numpy)
        r = solve(p, formulation, solver=solver, obstacle_model="paper")
        out[formulation] = [r.status, r.objective, r.b.tolist()]
    out["origin"] = dict(native.ORIGIN)
    print(json.dumps(out))
""")


def _probe(cache: Path, installed: Path | None = None, runtime: bool = True) -> dict:
    env = dict(os.environ, JERKPLAN_CACHE=str(cache), JERKPLAN_NATIVE="runtime" if runtime else "auto")
    args = [sys.executable, "-c", _PROBE] + ([str(installed)] if installed else [])
    done = subprocess.run(args, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"exit {done.returncode}: {done.stderr[-3000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The probe's results from freshly built libraries, and that pristine cache to copy."""
    if native.compiler() is None:
        pytest.skip("no C compiler on this machine")
    cache = tmp_path_factory.mktemp("pristine")
    out = _probe(cache)
    for name in NAMES:
        assert out["origin"][name].startswith("cache"), out["origin"][name]
    return out, cache


@pytest.fixture(scope="module")
def foreign_library(tmp_path_factory):
    """A valid shared library that defines none of the API's functions."""
    if native.compiler() is None:
        pytest.skip("no C compiler on this machine")
    d = tmp_path_factory.mktemp("foreign")
    (d / "f.c").write_text("int jerkplan_unrelated(void) { return 1; }\n")
    lib = d / f"foreign{native.SUFFIX}"
    subprocess.run([*native.compiler(), *native.FLAGS, str(d / "f.c"), "-o", str(lib)], check=True)
    return lib.read_bytes()


def _fresh_cache(reference, tmp_path) -> Path:
    cache = tmp_path / "cache"
    shutil.copytree(reference[1], cache)
    return cache


def _cached(cache: Path, name: str) -> Path:
    return cache / native.cache_path(name, native.extra_flags()).name


def _same_results(out, ref):
    for formulation in ("lp", "qp"):
        assert out[formulation][0] == ref[formulation][0] == "solved", (out[formulation][0], ref[formulation][0])
        assert out[formulation][1] == ref[formulation][1], formulation
        np.testing.assert_array_equal(out[formulation][2], ref[formulation][2])


# ---------------------------------------------------------------------------- loading at all
def test_every_native_library_builds_and_loads():
    """Where a C compiler exists, every library must load (built at install time or, if stale,
    now): a compiler error fails here loudly instead of skipping the solvers' tests."""
    missing = {name: native.ORIGIN.get(name) for name in NAMES if native.functions(name) is None}
    if missing and native.compiler() is None:
        pytest.skip("no C compiler on this machine (and no library built at install time)")
    assert not missing, missing


@NO_COMPILER
def test_the_install_step_built_current_libraries():
    """``pip install -e .`` (``make install``) built every library into ``problems/_native`` and
    they are current for today's sources, so nothing is compiled at run time."""
    if native.mode() != "auto" or native.extra_flags():
        pytest.skip("JERKPLAN_NATIVE or JERKPLAN_NATIVE_CFLAGS ask for run-time builds")
    for name in NAMES:
        why = native.verify(native.installed_path(name), name, native.build_key(name))
        assert not why, f"{name}: installed library {why}: run `make native` (or make install)"


def _as_installed(reference, directory: Path) -> Path:
    """The pristine cache copied into ``directory`` under the install step's names (the same
    build, keyed without extra flags)."""
    directory.mkdir()
    for name in NAMES:
        src = _cached(reference[1], name)
        shutil.copy(src, native.installed_path(name, directory))
        shutil.copy(native.checksum_path(src), native.checksum_path(native.installed_path(name, directory)))
    return directory


def test_build_all_rebuilds_only_what_does_not_verify(reference, tmp_path):
    """The install step's builder (setup.py, ``make native``) on a directory with one library
    damaged: exactly that one is rebuilt, with its checksum, and then verifies."""
    if native.extra_flags():
        pytest.skip("JERKPLAN_NATIVE_CFLAGS: the cache is keyed by other flags than an install")
    installed = _as_installed(reference, tmp_path / "installed")
    before = {p.name: p.stat().st_mtime_ns for p in installed.iterdir()}
    path = native.installed_path("jerk_kernel", installed)
    path.write_bytes(path.read_bytes()[:100])
    assert native.build_all(installed, stale_only=True) == {name: "" for name in NAMES}
    after = {p.name: p.stat().st_mtime_ns for p in installed.iterdir()}
    assert {k for k in after if after[k] != before[k]} == {path.name, path.name + ".sha256"}
    for name in NAMES:
        lib = native.installed_path(name, installed)
        assert native.verify(lib, name, native.build_key(name)) == ""
        digest, key = native.checksum_path(lib).read_text().split()
        assert digest == hashlib.sha256(lib.read_bytes()).hexdigest() and key == native.build_key(name)


def test_a_build_failure_says_why(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert "no C compiler" in native.build("jerk_kernel", tmp_path / "x.so")
    assert not any(tmp_path.iterdir())
    monkeypatch.setenv("CC", sys.executable)  # a real command that refuses the compiler's flags
    why = native.build("jerk_kernel", tmp_path / "x.so")
    assert "failed" in why and not any(tmp_path.iterdir()), why


# ---------------------------------------------------------------------------- verification
@NO_COMPILER
def test_verify_names_every_kind_of_damage(tmp_path, foreign_library):
    name, key = "jerk_kernel", native.build_key("jerk_kernel")
    path = tmp_path / f"{name}{native.SUFFIX}"
    assert native.verify(path, name, key) == "missing"
    assert native.build(name, path) == ""
    good, checksum = path.read_bytes(), native.checksum_path(path)
    assert native.verify(path, name, key) == ""
    assert native.verify(path, name, native.build_key("banded_ipm")).startswith("stale")
    for damaged in (good[: len(good) // 2], b"", np.random.default_rng(0).bytes(len(good))):
        path.write_bytes(damaged)
        assert native.verify(path, name, key).startswith("damaged")
    path.write_bytes(foreign_library)
    checksum.write_text(f"{hashlib.sha256(foreign_library).hexdigest()} {key}\n")  # a forged checksum
    assert native.verify(path, name, key) == ("lacks the function(s) jerk_braking_envelope, jerk_earliest_times, "
                                              "jerk_overrun, jerk_passes")
    checksum.write_text("garbage")
    assert native.verify(path, name, key) == "a malformed checksum file"
    checksum.unlink()
    assert native.verify(path, name, key) == "no checksum file beside it"


def test_elf_symbols_of_good_and_broken_files(reference):
    data = _cached(reference[1], "banded_simplex").read_bytes()
    if native.elf_symbols(data) is None:
        pytest.skip("not an ELF platform: symbols are checked after loading")
    assert set(native_api.LIBRARIES["banded_simplex"].functions) <= native.elf_symbols(data)
    assert "ratio_test" not in native.elf_symbols(data)  # static: not part of the API
    for broken in (data[: len(data) // 2], data[:64], data[:5] + b"\7" + data[6:]):
        with pytest.raises(native._Malformed):
            native.elf_symbols(broken)
    assert native.elf_symbols(b"not an ELF file") is None


def test_modes_flags_and_signatures_are_checked(monkeypatch):
    monkeypatch.setenv("JERKPLAN_NATIVE", "sometimes")
    with pytest.raises(UnknownNameError, match="JERKPLAN_NATIVE='sometimes'"):
        native.mode()
    monkeypatch.setenv("JERKPLAN_NATIVE", "runtime")
    assert native.mode() == "runtime"
    plain = native.cache_path("banded_ipm")
    monkeypatch.setenv("JERKPLAN_NATIVE_CFLAGS", "-fsanitize=address -g")
    assert native.extra_flags() == ("-fsanitize=address", "-g")
    assert native.library_path(native.source_of("banded_ipm")) != plain  # its own cache entry
    with pytest.raises(ValueError, match="not that of jerkplan_native.h"):
        native.functions("jerk_kernel", {"jerk_passes": ([], None)})
    with pytest.raises(KeyError):
        native_api.library_of("elsewhere/jerk_kernel.c.bak")


# ---------------------------------------------------------------------------- damaged caches
def _damage(path: Path, kind: str, foreign: bytes) -> None:
    data = path.read_bytes()
    if kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "random":
        path.write_bytes(np.random.default_rng(1).bytes(len(data)))
    elif kind in ("foreign", "foreign with its checksum"):
        path.write_bytes(foreign)
        if kind == "foreign with its checksum":  # only the symbol check can tell
            digest, key = native.checksum_path(path).read_text().split()
            native.checksum_path(path).write_text(f"{hashlib.sha256(foreign).hexdigest()} {key}\n")
    else:
        raise ValueError(kind)


@pytest.mark.parametrize("kind", ["empty", "random", "foreign", "foreign with its checksum"])
def test_a_damaged_cached_library_is_rebuilt_not_loaded(kind, reference, foreign_library, tmp_path):
    """The jerk kernel's cached library damaged: the next run rebuilds it, and the answers are
    those of a clean build, given by the C code (no silent, permanent switch to a fallback)."""
    cache = _fresh_cache(reference, tmp_path)
    path = _cached(cache, "jerk_kernel")
    _damage(path, kind, foreign_library)
    out = _probe(cache)
    _same_results(out, reference[0])
    assert "cached library" in out["origin"]["jerk_kernel"] and "rebuilt" in out["origin"]["jerk_kernel"]
    assert native.verify(path, "jerk_kernel", native.build_key("jerk_kernel", native.extra_flags())) == ""


def test_every_library_truncated_at_once_is_rebuilt_and_stays_repaired(reference, tmp_path, foreign_library):
    """Truncated to half (what gave SIGBUS on every run): all four rebuilt, then loaded as is."""
    cache = _fresh_cache(reference, tmp_path)
    for name in NAMES:
        _damage(_cached(cache, name), "truncated", foreign_library)
    out = _probe(cache)
    _same_results(out, reference[0])
    for name in NAMES:
        assert "rebuilt" in out["origin"][name], out["origin"][name]
    again = _probe(cache)
    assert again["origin"] == {name: f"cache ({_cached(cache, name)})" for name in NAMES}


def test_a_damaged_installed_library_is_bypassed_and_left_alone(reference, tmp_path, foreign_library):
    """The install-time libraries load first; a damaged one is not loaded nor written over (the
    package directory may be read-only): the cache serves it instead."""
    if native.extra_flags():
        pytest.skip("JERKPLAN_NATIVE_CFLAGS: the installed libraries are not used")
    installed = _as_installed(reference, tmp_path / "installed")
    broken = native.installed_path("banded_ipm", installed)
    _damage(broken, "random", foreign_library)
    damaged = broken.read_bytes()
    out = _probe(tmp_path / "cache", installed=installed, runtime=False)
    _same_results(out, reference[0])
    for name in NAMES:
        if name == "banded_ipm":
            assert out["origin"][name].startswith("cache") and "installed library damaged" in out["origin"][name]
        else:
            assert out["origin"][name] == f"installed ({native.installed_path(name, installed)})"
    assert broken.read_bytes() == damaged
