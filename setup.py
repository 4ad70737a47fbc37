"""Build jerkplan's C code at install time (``pip install .`` or ``pip install -e .``).

Everything else about the package is in ``pyproject.toml``. The C sources are plain shared
libraries loaded with ctypes (no Python C API), so the build step is jerkplan's own
(:func:`problems.native.build_all`, the same compiler command and flags as the run-time
fallback, each library written with its SHA-256 beside it) rather than distutils'
extension-module build. Where there is no C compiler the installation still succeeds and the
pure-Python fallbacks are used; where the compiler fails, the installation succeeds too, with a
warning, and ``make test`` fails loudly (``tests/test_native.py``).
"""

import sys
import types
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent


def _native():
    """``problems.native`` without running ``problems/__init__.py`` (which needs numpy and
    CasADi, not installed in the build environment): a bare package object for its path."""
    if "problems" not in sys.modules:
        package = types.ModuleType("problems")
        package.__path__ = [str(ROOT / "problems")]
        sys.modules["problems"] = package
    from problems import native

    return native


class BuildNative(build_ext):
    """Compiles each library of ``problems.native_api.LIBRARIES`` into ``problems/_native/`` of
    the build tree (a wheel) or of the source tree (an editable install)."""

    def run(self):
        native = _native()
        in_place = self.inplace or getattr(self, "editable_mode", False)
        target = native.INSTALLED_DIR if in_place else Path(self.build_lib) / "problems" / "_native"
        if native.compiler() is None:
            print("jerkplan: no C compiler (cc, or $CC): the pure-Python fallbacks will be used", file=sys.stderr)
            self._outputs = []
            return
        results = native.build_all(target)
        for name, why in results.items():
            if why:
                print(f"jerkplan: WARNING: {name} was not built: {why}", file=sys.stderr)
        self._outputs = [str(p) for name, why in results.items() if not why
                         for p in (native.installed_path(name, target),
                                   native.checksum_path(native.installed_path(name, target)))]

    def get_outputs(self):
        return list(getattr(self, "_outputs", []))

    def get_output_mapping(self):
        return {}


# One Extension per library, for the wheel's platform tag and the build_ext command to run;
# BuildNative decides what is built and where.
setup(
    ext_modules=[Extension(f"problems._native.{name}", sources=[library.source])
                 for name, library in _native().native_api.LIBRARIES.items()],
    cmdclass={"build_ext": BuildNative},
)
