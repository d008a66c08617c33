"""``python -m sdrepro`` / ``sdrepro`` (``sdrepro.__main__``): usage, version, dispatch, exit codes.

The command modules themselves are tested in ``test_cli_run.py``, ``test_stability.py``
and ``test_cli_export.py``; here only the dispatcher: which function a command reaches
with which arguments, and the one-thread BLAS default it sets before numpy loads.
"""
from __future__ import annotations

import importlib
import os
import subprocess
import sys
import types

import pytest

import sdrepro
from sdrepro import __main__ as entry
from sdrepro.__main__ import main as sdrepro_main


def test_version_and_usage(capsys):
    assert sdrepro_main(["--version"]) == 0
    assert capsys.readouterr().out == f"sdrepro {sdrepro.__version__}\n"
    assert sdrepro_main(["-V"]) == 0 and capsys.readouterr().out == f"sdrepro {sdrepro.__version__}\n"
    assert sdrepro_main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: sdrepro ") and "export" in out
    assert sdrepro_main(["--help"]) == 0
    # one line per command, in the table's order
    listed = capsys.readouterr().out.split("commands:\n", 1)[1]
    lines = [ln.split()[0] for ln in listed.splitlines()]
    assert lines == list(entry.COMMANDS)
    assert sdrepro_main(["nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sdrepro: unknown command 'nope'") and "usage: sdrepro " in err


def test_every_command_names_a_callable_of_its_module():
    assert {"run", "validate", "stability", "export"} <= set(entry.COMMANDS)
    for name, (module, func, help_text) in entry.COMMANDS.items():
        assert callable(getattr(importlib.import_module(module), func)), name
        assert help_text and "\n" not in help_text, name


def test_dispatch_passes_the_rest_of_argv_and_returns_an_int(monkeypatch):
    seen = []
    fake = types.ModuleType("fake_cmd")
    fake.go = lambda argv: seen.append(argv)  # returns None: exit code 0
    fake.fail = lambda argv: 1
    monkeypatch.setitem(sys.modules, "fake_cmd", fake)
    monkeypatch.setitem(entry.COMMANDS, "go", ("fake_cmd", "go", "test"))
    monkeypatch.setitem(entry.COMMANDS, "fail", ("fake_cmd", "fail", "test"))
    assert sdrepro_main(["go", "a", "--b", "c"]) == 0
    assert seen == [["a", "--b", "c"]]
    assert sdrepro_main(["fail"]) == 1


@pytest.mark.parametrize("given,expected", [(None, "1"), ("3", "3")])
def test_one_blas_thread_unless_the_user_says_otherwise(given, expected):
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = given
    code = ("import os, sys; import sdrepro.__main__; "
            "print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'], "
            "'numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == [expected, expected, "False"]  # set before any numpy import


def test_python_dash_m_exits_with_the_commands_code():
    proc = subprocess.run([sys.executable, "-m", "sdrepro", "nope"], capture_output=True, text=True)
    assert proc.returncode == 2 and "unknown command 'nope'" in proc.stderr


def test_every_reproduction_script_sets_one_blas_thread_before_numpy():
    """Each script under reproductions/ defaults OPENBLAS_NUM_THREADS and OMP_NUM_THREADS to 1
    before it imports anything outside the standard library (numpy reads them once, when it
    loads OpenBLAS). A script without
    them let OpenBLAS thread the far-field inversion, whose cost at N = 25 on a busy 2-core
    machine then grew ~25-fold and set the accuracy atlas's T_inv = 0.01 wall times."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "reproductions"
    scripts = sorted(root.glob("*.py"))
    assert len(scripts) >= 10
    for path in scripts:
        body = ast.parse(path.read_text()).body
        seen, before_other_imports = set(), True
        for node in body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = ({a.name for a in node.names} if isinstance(node, ast.Import)
                         else {node.module})
                if not all(n.split(".")[0] in sys.stdlib_module_names for n in names):
                    before_other_imports = False
            elif (before_other_imports and isinstance(node, ast.Expr)
                  and isinstance(node.value, ast.Call)
                  and ast.unparse(node.value.func) == "os.environ.setdefault"):
                key, value = (ast.literal_eval(a) for a in node.value.args)
                if value == "1":
                    seen.add(key)
        assert seen == {"OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"}, (path.name, seen)
