"""The Examples of the public API's docstrings run, from the repository's root, so none goes stale."""

import doctest
import importlib
from pathlib import Path

import pytest

import hingebody as hb

ROOT = Path(__file__).resolve().parents[1]
MODULES = ["hingebody.readers", "hingebody.readers.csv", "hingebody.readers.ev5", "hingebody.readers.isomme",
           "hingebody.readers.runfolder", "hingebody.metrics", "hingebody.testing", "hingebody.calibration.procedure",
           "hingebody.identification.problem", "hingebody.identification.procedure", "hingebody.vehicle_reader",
           "hingebody.engine", "hingebody.result"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    monkeypatch.delenv("HINGEBODY_REGEN", raising=False)
    public = {n: getattr(hb, n) for n in hb.__all__ if n != "__version__"}
    res = doctest.testmod(importlib.import_module(name), extraglobs=public, optionflags=doctest.ELLIPSIS,
                          verbose=False, report=True)
    assert res.failed == 0, f"{res.failed} of {res.attempted} examples in {name} failed (see the output above)"


def test_every_public_function_has_a_numpydoc_parameters_or_returns_section():
    missing = [n for n in hb.__all__ if callable(getattr(hb, n)) and not isinstance(getattr(hb, n), type)
               and not any(s in (getattr(hb, n).__doc__ or "") for s in ("Parameters\n", "Returns\n"))]
    assert not missing, f"public functions without numpydoc sections: {', '.join(missing)}"



def test_every_public_name_of_the_package_has_a_docstring():
    """Every class, function, method and property whose name has no leading underscore, in the modules
    whose name has none, says what it is."""
    import ast
    missing = []

    def walk(body, prefix, path):
        for n in body:
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and not n.name.startswith("_"):
                if not ast.get_docstring(n):
                    missing.append(f"{path.relative_to(ROOT)}: {prefix}{n.name}")
                if isinstance(n, ast.ClassDef):
                    walk(n.body, f"{prefix}{n.name}.", path)
    for path in sorted((ROOT / "hingebody").rglob("*.py")):
        if path.name == "__init__.py" or not path.name.startswith("_"):
            walk(ast.parse(path.read_text()).body, "", path)
    assert not missing, "public names without a docstring: " + ", ".join(missing)
