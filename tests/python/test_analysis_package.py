"""Package surface: re-exports resolve; no compiled extension; matplotlib stays lazy."""

import os
import subprocess
import sys

import chargedem.analysis as analysis


def test_all_names_resolve():
    for name in analysis.__all__:
        assert getattr(analysis, name) is not None, name
    assert callable(analysis.segregation)


def test_import_is_pure_python_and_lazy():
    code = (
        "import sys, chargedem.analysis\n"
        "bad = [m for m in sys.modules if m.startswith('chargedem._core') or m.startswith('matplotlib')]\n"
        "print(','.join(bad))\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == ""
