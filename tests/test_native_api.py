"""The Python mirror of the C API (``problems/native_api.py``) against ``jerkplan_native.h``: the
header is parsed here, so a code, a prototype or a library changed on one side only fails."""

from __future__ import annotations

import re

import pytest

from problems import native, native_api


def _header_text() -> str:
    text = native_api.HEADER.read_text()
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)  # comments
    return text


def _header_constants() -> dict[str, int]:
    return {name: int(value) for name, value in
            re.findall(r"^\s*#define\s+(JP_\w+)\s+\(?\s*(-?\d+)\s*\)?\s*$", _header_text(), flags=re.M)}


def _c_type(declaration: str) -> str:
    """The type of a parameter declaration without its name, spaced as ``const double *``."""
    decl = re.sub(r"\s*\*\s*", " * ", declaration).split()
    if len(decl) > 1 and re.fullmatch(r"[A-Za-z_]\w*", decl[-1]) and decl[-1] not in ("long", "double", "char"):
        decl = decl[:-1]  # the parameter's name
    return re.sub(r" \*", " *", " ".join(decl)).replace("* *", "**").strip()


def _header_prototypes() -> dict[str, tuple[str, list[str]]]:
    text = re.sub(r"^\s*#.*$", " ", _header_text(), flags=re.M)  # preprocessor lines
    text = re.sub(r"typedef\s+struct\s*\{.*?\}\s*\w+\s*;", " ", text, flags=re.S)
    # static inline helpers have bodies: drop each from its signature to its matching brace
    while (m := re.search(r"static\s+inline[^{;]*\{", text)):
        depth, i = 1, m.end()
        while depth:
            depth += {"{": 1, "}": -1}.get(text[i], 0)
            i += 1
        text = text[:m.start()] + text[i:]
    out = {}
    for ret, name, params in re.findall(r"([A-Za-z_][\w\s\*]*?)\b([A-Za-z_]\w*)\s*\(([^;{}()]*)\)\s*;", text):
        out[name] = (_c_type(ret), [_c_type(p) for p in params.split(",") if p.strip() and p.strip() != "void"])
    return out


def test_the_parser_reads_what_it_should():
    assert _c_type("const double *lr") == "const double *"
    assert _c_type("signed char *side") == "signed char *"
    assert _c_type("long n") == "long" and _c_type("long") == "long"
    protos = _header_prototypes()
    assert "jp_rows_valid" not in protos  # a static inline helper, not part of the ABI
    assert protos["jerk_passes"][0] == "void" and len(protos["banded_lp_ipm"][1]) == 24


def test_constants_match_the_header():
    assert _header_constants() == native_api.CONSTANTS
    assert native_api.API_VERSION == native_api.CONSTANTS["JP_API_VERSION"]
    codes = {k: v for k, v in native_api.CONSTANTS.items() if not k.startswith(("JP_SIDE", "JP_API"))}
    assert all(v < 0 for v in codes.values()) and len(set(codes.values())) == len(codes)  # distinct failures
    for name, value in codes.items():
        assert getattr(native_api, name[3:]) == value, name


def test_prototypes_match_the_header():
    declared = _header_prototypes()
    mirrored = {fn: proto for lib in native_api.LIBRARIES.values() for fn, proto in lib.functions.items()}
    assert declared.keys() == mirrored.keys()
    for fn, proto in mirrored.items():
        assert declared[fn] == (proto[0], list(proto[1])), fn


def test_every_caller_uses_the_api_signatures():
    """Callers that keep their own copy of a signature (the obstacle filter's) must agree."""
    from problems import obstacle_filter

    api = native_api.LIBRARIES["obstacle_kernel"].functions
    for fn, sig in obstacle_filter._KERNEL_SIGNATURE.items():
        assert tuple(sig) == tuple(native_api.ctypes_signature(api[fn])), fn


def test_each_library_exports_exactly_its_functions():
    """Each built library's dynamic symbols are the functions the mirror assigns it (its other
    routines are static), so the mirror also says which library a function lives in."""
    checked = 0
    for name, lib in native_api.LIBRARIES.items():
        if native.functions(name) is None:
            continue
        path = native.ORIGIN[name].split("(", 1)[1].split(")", 1)[0]
        with open(path, "rb") as f:
            symbols = native.elf_symbols(f.read())
        if symbols is None:
            pytest.skip("not an ELF platform")
        assert symbols - {"_init", "_fini"} == set(lib.functions), name
        assert native_api.library_of(native.source_of(name)) == name
        checked += 1
    if not checked:
        if native.compiler() is None:
            pytest.skip("no C compiler on this machine")
        pytest.fail("a C compiler exists but no native library loads")
