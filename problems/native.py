"""jerkplan's C code: built at install time, verified before it is loaded, rebuilt when it must be.

The four C sources (:data:`problems.native_api.LIBRARIES`: the two filter kernels and the two
banded solvers) share one header, ``problems/jerkplan_native.h``, and are compiled into plain
shared libraries that :mod:`ctypes` loads (no Python C API involved):

* **at install time**, by ``setup.py`` (``pip install -e .`` or a wheel build), into
  ``problems/_native/`` (:func:`build_all`); ``make native`` does the same after a C source
  changed (``make test`` runs it when one did);
* **at run time, as a fallback**, when the installed library is missing, stale (built from
  another version of its source, the header or the flags) or damaged: into a per-user cache
  (``$JERKPLAN_CACHE``, else ``$XDG_CACHE_HOME/jerkplan`` or ``~/.cache/jerkplan``), keyed by
  a hash of all of those.

Every library is written with a SHA-256 of its bytes beside it (``<name>.so.sha256``, with
the key of what it was built from) and is loaded only after that checksum, the key and the
presence of every function of the API in its dynamic symbol table are verified
(:func:`verify`): a truncated, emptied, overwritten or foreign library is rebuilt, never
handed to the dynamic loader (a truncated ELF file killed every later run with SIGBUS).
Writes are atomic (a temporary file and :func:`os.replace`), so concurrent processes see a
whole library or none.

Without a C compiler (``$CC``, else Python's own ``CC``, else ``cc``) at install time the
installation still succeeds; without one at run time either, :func:`functions` returns
``None`` and every user of it runs its pure-Python path.

Environment: ``JERKPLAN_NATIVE=runtime`` ignores the installed libraries (the cache only:
what the cache tests use); ``JERKPLAN_NATIVE_CFLAGS`` adds compiler flags (``make sanitize``:
AddressSanitizer and UBSan), which also ignores the installed libraries and keys the cache.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import struct
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from . import native_api

# IEEE semantics as in Python: no fast-math, no fused multiply-add contraction
FLAGS = ("-O2", "-fPIC", "-shared", "-fno-fast-math", "-ffp-contract=off", "-std=c99")
SUFFIX = ".dll" if sys.platform == "win32" else ".so"
#: The directory holding ``problems/`` and ``formulations/`` (the sources' paths start there).
ROOT = Path(__file__).resolve().parents[1]
#: Where the install-time build puts the libraries.
INSTALLED_DIR = Path(__file__).resolve().with_name("_native")
# part of every key: a new loader or API version never reads an older build as its own
_KEY_TAG = f"jerkplan-native api {native_api.API_VERSION} loader 1".encode()


def cache_dir() -> Path:
    """Where libraries compiled at run time are kept."""
    if os.environ.get("JERKPLAN_CACHE"):
        return Path(os.environ["JERKPLAN_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "jerkplan"


def compiler() -> list[str] | None:
    """The C compiler command, or ``None`` if none is on the PATH."""
    cc = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    cmd = shlex.split(cc)
    return cmd if cmd and shutil.which(cmd[0]) else None


def extra_flags() -> tuple[str, ...]:
    """Compiler flags added by ``$JERKPLAN_NATIVE_CFLAGS`` (e.g. sanitizers)."""
    return tuple(shlex.split(os.environ.get("JERKPLAN_NATIVE_CFLAGS", "")))


def mode() -> str:
    """``"auto"`` (installed libraries first) or ``"runtime"`` (``$JERKPLAN_NATIVE``)."""
    value = os.environ.get("JERKPLAN_NATIVE", "auto").strip().lower() or "auto"
    if value not in ("auto", "runtime"):
        from .errors import UnknownNameError

        raise UnknownNameError(f"JERKPLAN_NATIVE={value!r} is unknown: use 'auto' or 'runtime'")
    return value


def source_of(name: str) -> Path:
    """The C source of library ``name``."""
    return ROOT / native_api.LIBRARIES[name].source


def build_key(name: str, extra: tuple[str, ...] = ()) -> str:
    """SHA-256 of everything a build of ``name`` depends on: its source, the header, the flags
    (with ``extra``) and the platform."""
    h = hashlib.sha256(_KEY_TAG)
    for part in (source_of(name).read_bytes(), native_api.HEADER.read_bytes(), " ".join(FLAGS + extra).encode(),
                 sys.platform.encode(), (sysconfig.get_config_var("MULTIARCH") or "").encode()):
        h.update(len(part).to_bytes(8, "little") + part)
    return h.hexdigest()


def installed_path(name: str, directory: Path | None = None) -> Path:
    """The install-time library of ``name`` (in :data:`INSTALLED_DIR` unless ``directory``)."""
    return (INSTALLED_DIR if directory is None else Path(directory)) / f"{name}{SUFFIX}"


def cache_path(name: str, extra: tuple[str, ...] = ()) -> Path:
    """The run-time library of ``name`` in the cache, for the flags ``extra``."""
    return cache_dir() / f"{name}-{build_key(name, extra)[:16]}{SUFFIX}"


def library_path(source: Path) -> Path:
    """The cached run-time library of ``source`` (with the current ``$JERKPLAN_NATIVE_CFLAGS``)."""
    return cache_path(native_api.library_of(source), extra_flags())


def checksum_path(library: Path) -> Path:
    """The file beside ``library`` that records its SHA-256 and its build key."""
    return library.with_name(library.name + ".sha256")


# ---------------------------------------------------------------------------- verification
class _Malformed(Exception):
    """The bytes are not a well-formed ELF shared library."""


def elf_symbols(data: bytes) -> set[str] | None:
    """The defined global symbols of an ELF shared library's dynamic symbol table, or ``None``
    when ``data`` is not ELF at all (another platform's format: checked after loading).

    Raises
    ------
    _Malformed
        An ELF file whose headers point outside it or that has no dynamic symbol table.
    """
    if data[:4] != b"\x7fELF":
        return None
    try:
        wide, order = {1: False, 2: True}[data[4]], {1: "<", 2: ">"}[data[5]]
        if wide:
            shoff, = struct.unpack_from(order + "Q", data, 0x28)
            shentsize, shnum = struct.unpack_from(order + "HH", data, 0x3A)
            sec_fmt, sym_fmt = order + "IIQQQQIIQQ", order + "IBBHQQ"
        else:
            shoff, = struct.unpack_from(order + "I", data, 0x20)
            shentsize, shnum = struct.unpack_from(order + "HH", data, 0x2E)
            sec_fmt, sym_fmt = order + "IIIIIIIIII", order + "IIIBBH"
        if shnum == 0 or shentsize < struct.calcsize(sec_fmt) or shoff + shnum * shentsize > len(data):
            raise _Malformed("section headers outside the file")
        sections = [struct.unpack_from(sec_fmt, data, shoff + i * shentsize) for i in range(shnum)]
        # (name, type, flags, addr, offset, size, link, info, align, entsize)
        dynsym = [sec for sec in sections if sec[1] == 11]  # SHT_DYNSYM
        if not dynsym:
            raise _Malformed("no dynamic symbol table")
        _, _, _, _, offset, size, link, _, _, entsize = dynsym[0]
        if link >= shnum or entsize < struct.calcsize(sym_fmt) or offset + size > len(data):
            raise _Malformed("dynamic symbol table outside the file")
        str_off, str_size = sections[link][4], sections[link][5]
        if str_off + str_size > len(data):
            raise _Malformed("string table outside the file")
        names = set()
        for pos in range(offset, offset + size - entsize + 1, entsize):
            fields = struct.unpack_from(sym_fmt, data, pos)
            st_name, (st_info, st_shndx) = fields[0], ((fields[1], fields[3]) if wide else (fields[3], fields[5]))
            if st_shndx == 0 or (st_info >> 4) not in (1, 2) or st_name >= str_size:  # undefined, local
                continue
            end = data.find(b"\0", str_off + st_name, str_off + str_size)
            if end < 0:
                raise _Malformed("unterminated symbol name")
            names.add(data[str_off + st_name:end].decode("ascii", "replace"))
        return names
    except (KeyError, IndexError, struct.error) as exc:
        raise _Malformed(str(exc)) from None


def verify(path: Path, name: str, key: str) -> str:
    """Why the library at ``path`` must not be loaded as ``name`` built with ``key``, or ``""``.

    It must exist, have its checksum file, have been built from ``key`` (the source, header and
    flags of now), match its recorded SHA-256 and export every function of the API.
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return f"unreadable ({exc})"
    try:
        recorded = checksum_path(path).read_text().split()
    except OSError:
        return "no checksum file beside it"
    if len(recorded) != 2:
        return "a malformed checksum file"
    if recorded[1] != key:
        return "stale (built from another source, header or flags)"
    if hashlib.sha256(data).hexdigest() != recorded[0]:
        return "damaged (its SHA-256 differs from the one recorded at build time)"
    try:
        symbols = elf_symbols(data)
    except _Malformed as exc:
        return f"not a well-formed shared library ({exc})"
    if symbols is not None:
        missing = sorted(set(native_api.LIBRARIES[name].functions) - symbols)
        if missing:
            return f"lacks the function(s) {', '.join(missing)}"
    return ""


# ---------------------------------------------------------------------------- building
def build(name: str, target: Path, extra: tuple[str, ...] = ()) -> str:
    """Compile library ``name`` (with the flags ``extra``) into ``target``, its checksum file
    beside it; ``""`` on success, else why not (no compiler, the compiler's own errors, ...)."""
    cc = compiler()
    if cc is None:
        return "no C compiler (cc, or $CC) on this machine"
    tmp = tmp_sum = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{name}.", suffix=SUFFIX)
        os.close(fd)
        cmd = [*cc, *FLAGS, *extra, "-I", str(native_api.HEADER.parent), str(source_of(name)), "-o", tmp, "-lm"]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if done.returncode != 0:
            return f"{' '.join(cmd)} failed:\n{done.stderr.strip()}"
        data = Path(tmp).read_bytes()
        try:
            symbols = elf_symbols(data)
        except _Malformed as exc:
            return f"the compiler wrote no well-formed shared library ({exc})"
        missing = sorted(set(native_api.LIBRARIES[name].functions) - (symbols if symbols is not None else set()))
        if symbols is not None and missing:
            return f"{source_of(name)} does not define {', '.join(missing)}"
        fd, tmp_sum = tempfile.mkstemp(dir=target.parent, prefix=f".{name}.", suffix=".sha256")
        with os.fdopen(fd, "w") as out:
            out.write(f"{hashlib.sha256(data).hexdigest()} {build_key(name, extra)}\n")
        os.chmod(tmp, 0o755)  # (mkstemp's 0600 would hide a system-wide install from other users)
        os.chmod(tmp_sum, 0o644)
        # the library first: a reader that sees the new checksum with the old library (or the
        # reverse) finds a mismatch and rebuilds, it never loads what it did not verify
        os.replace(tmp, target)
        os.replace(tmp_sum, checksum_path(target))
        return ""
    except (OSError, subprocess.SubprocessError) as exc:  # no writable directory, compiler crashed, ...
        return f"building {name} failed: {exc}"
    finally:
        for leftover in (tmp, tmp_sum):
            if leftover is not None:
                Path(leftover).unlink(missing_ok=True)


def build_all(directory: Path | None = None, stale_only: bool = False) -> dict[str, str]:
    """Build every library into ``directory`` (default :data:`INSTALLED_DIR`), as at install
    time (``stale_only``: only those that do not verify there): ``name: ""`` for each one built
    or current, else ``name: why not``."""
    out = {}
    for name in native_api.LIBRARIES:
        path = installed_path(name, directory)
        current = stale_only and not verify(path, name, build_key(name))
        out[name] = "" if current else build(name, path)
    return out


# ---------------------------------------------------------------------------- loading
_FUNCTIONS: dict[str, dict | None] = {}
#: For each library loaded (or not) in this process: where from, or why not.
ORIGIN: dict[str, str] = {}


def _load(name: str) -> ctypes.CDLL | None:
    extra = extra_flags()
    reasons = []
    if mode() == "auto" and not extra:
        path = installed_path(name)
        why = verify(path, name, build_key(name))
        if not why:
            ORIGIN[name] = f"installed ({path})"
            return ctypes.CDLL(str(path))
        reasons.append(f"installed library {why}")
    path, key = cache_path(name, extra), build_key(name, extra)
    why = verify(path, name, key)
    if why:
        if why != "missing":
            reasons.append(f"cached library {why}: rebuilt")
        failure = build(name, path, extra)
        why = failure or verify(path, name, key)
        if why:
            ORIGIN[name] = "unavailable: " + "; ".join(reasons + [why])
            return None
    ORIGIN[name] = f"cache ({path})" + (f" [{'; '.join(reasons)}]" if reasons else "")
    return ctypes.CDLL(str(path))


def functions(library: str | Path, signatures: dict[str, tuple[list, object]] | None = None) -> dict | None:
    """The C functions of ``library`` (a name of :data:`~problems.native_api.LIBRARIES`, or the
    path of its source) with their ctypes signatures set from the API, or ``None`` when it can
    neither be loaded nor built. One load per library and process.

    ``signatures`` (``name: (argtypes, restype)``), if given, must be the API's: a caller's own
    copy is checked, never trusted.
    """
    name = library if isinstance(library, str) else native_api.library_of(library)
    api = native_api.LIBRARIES[name].functions
    if signatures is not None:
        for fn, sig in signatures.items():
            if fn not in api or tuple(sig) != tuple(native_api.ctypes_signature(api[fn])):
                raise ValueError(f"the signature given for {fn} is not that of jerkplan_native.h")
    if name not in _FUNCTIONS:
        found = None
        try:
            lib = _load(name)
        except OSError as exc:  # a verified library the dynamic loader still refuses
            ORIGIN[name] = f"unavailable: the dynamic loader refused it ({exc})"
            lib = None
        if lib is not None:
            found = {}
            for fn, prototype in api.items():
                try:
                    cfn = getattr(lib, fn)  # (checked in the symbol table already, where ELF)
                except AttributeError:
                    ORIGIN[name] = f"unavailable: it lacks the function {fn}"
                    found = None
                    break
                cfn.argtypes, cfn.restype = native_api.ctypes_signature(prototype)
                found[fn] = cfn
        _FUNCTIONS[name] = found
    return _FUNCTIONS[name]


def main(argv: list[str] | None = None) -> int:
    """``build [DIR]``: build every library that is missing or stale (as at install time; ``make
    native``; exit 1 if a compiler exists and fails); ``status``:
    where each one loads from, or why it does not (``python -c "from problems import native;
    native.main(['status'])"``)."""
    args = sys.argv[1:] if argv is None else argv
    if args[:1] == ["build"] and len(args) <= 2:
        if compiler() is None:  # not an error: the pure-Python fallbacks run
            print("jerkplan: no C compiler (cc, or $CC): nothing built", file=sys.stderr)
            return 0
        failures = {k: v for k, v in build_all(Path(args[1]) if len(args) == 2 else None, stale_only=True).items() if v}
        for name, why in failures.items():
            print(f"jerkplan: {name}: {why}", file=sys.stderr)
        return 1 if failures else 0
    if args == ["status"]:
        for name in native_api.LIBRARIES:
            functions(name)
            print(f"{name}: {ORIGIN[name]}")
        return 0
    print("usage: native.main(['build', DIR]) or native.main(['status'])", file=sys.stderr)
    return 2
