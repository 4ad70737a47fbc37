"""The layers import one way: problems <- formulations <- evaluation.

Each module of ``problems/`` is imported in a process that has imported no project module
before, and must not bring in any module of ``formulations`` or ``evaluation``; each module of
``formulations/`` must not bring in ``evaluation``; and none of ``evaluation/`` brings in
``figures`` or ``tests``. The imports a module makes only when a
function runs are checked by running the layer's work: the filters, scenarios, generator and
metrics of ``problems`` without ``formulations``, and a solve with every formulation without
``evaluation``.

One child interpreter per layer imports the third-party libraries (NumPy, SciPy, CasADi: not
what is checked, and slow to import) and then forks one process per module, so that every module
starts from the same clean state in about a millisecond instead of a second.
"""

from __future__ import annotations

import json
import os
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the project's packages, bottom up (figures and the tests use evaluation, nothing uses them)
LAYERS = ("problems", "formulations", "evaluation", "figures", "tests")
#: what each layer may not import: everything above it
ABOVE = {"problems": LAYERS[1:], "formulations": LAYERS[2:], "evaluation": LAYERS[3:]}

# Run in a fresh interpreter: for each module name on stdin, fork, import it in the child and
# report which project modules the import brought in.
_PROBE = r"""
import importlib, json, os, sys
import numpy, scipy, scipy.sparse, casadi  # third-party: shared by every child
names = json.loads(sys.stdin.read())
assert not [m for m in sys.modules if m.split(".")[0] in %(layers)r], "the probe imported the project"
out = {}
for name in names:
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            importlib.import_module(name)
            got = sorted(m for m in sys.modules if m.split(".")[0] in %(layers)r)
        except BaseException as exc:
            got = {"error": f"{type(exc).__name__}: {exc}"}
        os.write(w, json.dumps(got).encode())
        os._exit(0)
    os.close(w)
    data = b""
    while chunk := os.read(r, 65536):
        data += chunk
    os.close(r)
    os.waitpid(pid, 0)
    out[name] = json.loads(data)
print(json.dumps(out))
""" % {"layers": LAYERS}


def modules_of(package: str) -> list[str]:
    """Every module of ``package`` (recursively), from the files of this checkout."""
    names = [package]
    for info in pkgutil.walk_packages([str(ROOT / package)], prefix=f"{package}."):
        if not info.name.endswith("__main__"):  # running it is not importing it
            names.append(info.name)
    return names


def imported_by(names: list[str]) -> dict[str, list[str]]:
    """Per module name, the project modules importing it alone brings in."""
    if not hasattr(os, "fork"):
        pytest.skip("the probe forks one process per module (POSIX only)")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", _PROBE], input=json.dumps(names), capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def test_the_module_lists_are_complete():
    """The walk finds the modules the layout names (an empty walk would pass everything below)."""
    assert {"problems.metrics", "problems.families", "problems.generator", "problems.jerk_filter"} <= \
        set(modules_of("problems"))
    assert {"formulations.lp", "formulations.nlp", "formulations.verdict", "formulations.solvers"} <= \
        set(modules_of("formulations"))
    assert {"evaluation.bench.runner", "evaluation.bench.targets", "evaluation.cli"} <= set(modules_of("evaluation"))


@pytest.mark.parametrize("layer", ["problems", "formulations", "evaluation"])
def test_importing_a_module_brings_in_no_layer_above(layer):
    got = imported_by(modules_of(layer))
    errors = {m: g["error"] for m, g in got.items() if isinstance(g, dict)}
    assert not errors, errors
    # the probe sees what an import brings in: the module itself at least
    assert all(m in g for m, g in got.items()), got
    bad = {m: [x for x in g if x.split(".")[0] in ABOVE[layer]] for m, g in got.items()}
    bad = {m: xs for m, xs in bad.items() if xs}
    assert not bad, f"{layer} imports from above: {bad}"


def test_the_probe_sees_what_an_import_brings_in():
    """The same probe does see the layers below come in, and an upward import of tests."""
    got = imported_by(["evaluation.bench.runner", "tests.test_bench"])
    assert {"problems.families", "evaluation.bench.targets"} <= set(got["evaluation.bench.runner"])
    assert "tests" in got["tests.test_bench"] and "problems.scenario" in got["tests.test_bench"]


def _run(code: str) -> list[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    code += "\nimport sys, json\nprint(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in %r)))" % (LAYERS,)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def test_the_problems_layer_works_without_the_layers_above():
    """Scenarios, both filters, the generator, the families and the exact-model metrics run
    (imports inside functions included) without loading formulations or evaluation."""
    got = _run(
        "import numpy as np\n"
        "from problems import load_scenario, velocity_limit_filter, jerk_filter_problem\n"
        "from problems.generator import generate\n"
        "from problems.families import scaling_problem, perturbed\n"
        "from problems.metrics import measure\n"
        "for p in (load_scenario('onroad_cutin'), generate(0, 3), perturbed(scaling_problem(50, 'fixed_road'))):\n"
        "    jf = jerk_filter_problem(p, velocity_limit_filter(p).v_hat)\n"
        "    v = np.asarray(jf.v_f)\n"
        "    b = v * v\n"
        "    measure(p, b, np.gradient(b, p.s) / 2)\n")
    assert "problems.metrics" in got and "problems.obstacle_filter" in got
    assert not [m for m in got if m.split(".")[0] in ABOVE["problems"]], got


def test_every_formulation_solves_without_evaluation():
    got = _run(
        "from formulations import FORMULATIONS, solve\n"
        "from problems import load_scenario\n"
        "p = load_scenario('stop')\n"
        "rs = {f: solve(p, f) for f in FORMULATIONS}\n"
        "assert all(r.status for r in rs.values())\n")
    assert "formulations.nlp" in got and "formulations.verdict" in got
    assert not [m for m in got if m.startswith("evaluation")], got
