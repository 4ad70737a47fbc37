"""jerkplan's C code under AddressSanitizer and UBSan.

The libraries are built with ``-fsanitize=address,undefined`` (into their own cache,
``$JERKPLAN_CACHE/sanitize`` by default, through ``$JERKPLAN_NATIVE_CFLAGS``) and exercised
in a child Python whose allocator is ASan's (``LD_PRELOAD`` of the compiler's libasan; leak
detection off, Python leaks by design). Any sanitizer report fails: ASan and UBSan
(``-fno-sanitize-recover=all``) stop the child at the first error, and their reports go to log
files that are read back.

``make sanitize`` (``python -m tests.test_sanitize --fuzz 300``) runs the solver tests and the
native phase of the seeded fuzz (:mod:`tests.test_native_fuzz`, 300 problems) sanitized, then
the fuzz's reference phase (HiGHS, PIQP) unsanitized: CasADi loads its solver plugins with
``RTLD_DEEPBIND``, which ASan refuses, so tests that need those plugins skip under it
(:data:`NEEDS_CASADI_PLUGINS`). ``make test`` runs a short version
(:func:`test_native_code_is_clean_under_the_sanitizers`) where the compiler supports it.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SANITIZE_FLAGS = "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g"
#: The solver tests run sanitized by ``make sanitize``.
SOLVER_TESTS = ("tests/test_banded_simplex.py", "tests/test_banded_simplex_routines.py", "tests/test_banded_ipm.py",
                "tests/test_banded_ipm_routines.py", "tests/test_jerk_kernel.py", "tests/test_jerk_kernel_envelope.py",
                "tests/test_obstacle_filter_fast.py", "tests/test_native_api.py")


def _under_asan() -> bool:
    try:  # the process's global symbols: ASan's runtime is there when preloaded
        return hasattr(ctypes.CDLL(None), "__asan_init")
    except (OSError, TypeError):  # (no dlopen(NULL) on this platform)
        return False


#: Is this process running with ASan's runtime (the child of :func:`run_sanitized`)?
UNDER_ASAN = _under_asan()
#: For tests whose references are CasADi solver plugins (PIQP, HiGHS through CasADi).
NEEDS_CASADI_PLUGINS = pytest.mark.skipif(
    UNDER_ASAN, reason="CasADi loads solver plugins with RTLD_DEEPBIND, which AddressSanitizer refuses")
_REPORT_MARKS = ("ERROR: AddressSanitizer", "runtime error:", "ERROR: LeakSanitizer", "SUMMARY: ",
                 "AddressSanitizer:", "UndefinedBehaviorSanitizer")


def sanitizer_env(log_dir: Path) -> tuple[dict | None, str]:
    """The environment of a sanitized child, or ``(None, why not)`` where the C compiler has
    no AddressSanitizer runtime (or there is no compiler). Reports go to ``log_dir``."""
    from problems import native

    cc = native.compiler()
    if cc is None:
        return None, "no C compiler on this machine"
    try:
        asan = subprocess.run([*cc, "-print-file-name=libasan.so"], capture_output=True, text=True,
                              timeout=60).stdout.strip()
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f"the C compiler cannot be asked for its ASan runtime ({exc})"
    if not asan or not Path(asan).is_absolute() or not Path(asan).exists():
        return None, f"the C compiler ({' '.join(cc)}) has no AddressSanitizer runtime (libasan.so)"
    with tempfile.TemporaryDirectory() as tmp:  # can it build a sanitized shared library?
        src = Path(tmp) / "probe.c"
        src.write_text("int probe(int *a, int i) { return a[i] << i; }\n")
        done = subprocess.run([*cc, *native.FLAGS, *shlex.split(SANITIZE_FLAGS), str(src), "-o", str(Path(tmp) / "p.so")],
                              capture_output=True, text=True, timeout=120)
        if done.returncode != 0:
            return None, f"the C compiler cannot build with {SANITIZE_FLAGS}: {done.stderr.strip()[:300]}"
    env = dict(os.environ)
    env.update(JERKPLAN_NATIVE_CFLAGS=SANITIZE_FLAGS, JERKPLAN_CACHE=str(native.cache_dir() / "sanitize"),
               LD_PRELOAD=" ".join(filter(None, [asan, env.get("LD_PRELOAD", "")])),
               ASAN_OPTIONS=f"detect_leaks=0:log_path={log_dir / 'asan'}",
               UBSAN_OPTIONS=f"print_stacktrace=1:log_path={log_dir / 'ubsan'}",
               # CasADi loads its plugins with RTLD_DEEPBIND, which the ASan runtime refuses: a
               # second opinion on an 'infeasible' comes from jerkplan's own solvers only here
               JERKPLAN_CONFIRM_NATIVE_ONLY="1")
    return env, ""


def run_sanitized(args: list[str], env: dict, log_dir: Path, timeout: float = 1800) -> tuple[bool, str]:
    """Run ``python args`` sanitized: ``(clean, what it printed and any sanitizer report)``."""
    done = subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    reports = "".join(p.read_text(errors="replace") for p in sorted(log_dir.glob("*san.*")))
    output = done.stdout + done.stderr + reports
    clean = done.returncode == 0 and not reports and not any(mark in done.stderr for mark in _REPORT_MARKS)
    return clean, f"exit {done.returncode}\n{output[-6000:]}"


def sanitized_fuzz(count: int, seed: int, env: dict, log_dir: Path):
    """The fuzz's native phase sanitized, then its reference phase here: ``(clean, output,
    report)`` (``report`` None when the native phase did not finish)."""
    from tests import test_native_fuzz as fuzz

    results = log_dir / "native.json"
    clean, output = run_sanitized(["-m", "tests.test_native_fuzz", "--count", str(count), "--seed", str(seed),
                                   "--native-only", str(results)], env, log_dir)
    if not clean:
        return False, output, None
    return True, output, fuzz.run(count, seed, json.loads(results.read_text()))


def test_native_code_is_clean_under_the_sanitizers(tmp_path):
    """The C routines' edge-case tests (the braking envelope's too) and 30 fuzz problems (and the
    issue-11 reproducers) with the libraries built under ASan and UBSan: no report, and the
    verdicts of the unsanitized references."""
    env, why = sanitizer_env(tmp_path)
    if env is None:
        pytest.skip(why)
    clean, output = run_sanitized(["-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist",
                                   "tests/test_banded_simplex_routines.py", "tests/test_banded_ipm_routines.py",
                                   "tests/test_jerk_kernel_envelope.py"],
                                  env, tmp_path)
    assert clean, output
    assert "passed" in output and " skipped" not in output, output  # really run, not skipped
    clean, output, report = sanitized_fuzz(30, 3, env, tmp_path)
    assert clean, output
    assert not report.errors, "\n".join(report.errors)


def test_sanitizer_reports_are_caught(tmp_path):
    """The harness itself: an out-of-bounds write in a sanitized library is reported and fails
    the child, so a clean run above means something."""
    from problems import native

    env, why = sanitizer_env(tmp_path)
    if env is None:
        pytest.skip(why)
    src = tmp_path / "bad.c"
    src.write_text("#include <stdlib.h>\nint bad(void) { int *a = malloc(4 * sizeof(int)); a[4] = 1; "
                   "int r = a[0]; free(a); return r; }\n")
    lib = tmp_path / "bad.so"
    subprocess.run([*native.compiler(), *native.FLAGS, *shlex.split(SANITIZE_FLAGS), str(src), "-o", str(lib)],
                   check=True, capture_output=True)
    clean, output = run_sanitized(["-c", f"import ctypes; ctypes.CDLL({str(lib)!r}).bad()"], env, tmp_path)
    # (UBSan's object-size check or ASan's redzone, whichever sees it first)
    assert not clean and ("heap-buffer-overflow" in output or "runtime error: store" in output), output


def main(argv: list[str] | None = None) -> int:
    """``make sanitize``: the solver tests sanitized, then the fuzz (native phase sanitized);
    exit 1 on a sanitizer report, a failing test or a new disagreement, 2 if unsupported."""
    from tests import test_native_fuzz as fuzz

    parser = argparse.ArgumentParser(description="jerkplan's native code under ASan and UBSan")
    parser.add_argument("--fuzz", type=int, default=300, help="random problems of the fuzz")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="jerkplan-sanitize-") as tmp:
        log_dir = Path(tmp)
        env, why = sanitizer_env(log_dir)
        if env is None:
            print(f"sanitize: unsupported here: {why}", file=sys.stderr)
            return 2
        print(f"sanitize: libraries built with {SANITIZE_FLAGS} into {env['JERKPLAN_CACHE']}", flush=True)
        t0 = time.perf_counter()
        clean, output = run_sanitized(["-m", "pytest", "-q", "-n", "2", "-p", "no:cacheprovider", *SOLVER_TESTS],
                                      env, log_dir)
        print(output.strip().splitlines()[-1] if clean else output, flush=True)
        print(f"sanitize: solver tests {'clean' if clean else 'FAILED'} in {time.perf_counter() - t0:.0f} s", flush=True)
        if not clean:
            return 1
        t0 = time.perf_counter()
        clean, output, report = sanitized_fuzz(args.fuzz, args.seed, env, log_dir)
        if not clean:
            print(output, "\nsanitize: the fuzz's native phase FAILED under the sanitizers", file=sys.stderr)
            return 1
        fuzz.print_report(report, args.fuzz, args.seed, time.perf_counter() - t0)
        print(f"sanitize: no sanitizer report; {len(report.errors)} new disagreements")
        return 1 if report.errors else 0


if __name__ == "__main__":
    sys.exit(main())
