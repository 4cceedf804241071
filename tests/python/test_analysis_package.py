"""Package surface: re-exports resolve; no compiled extension; matplotlib stays lazy."""

import ast
import pathlib
import subprocess
import sys

import chargedem.analysis as analysis

ANALYSIS_DIR = pathlib.Path(analysis.__file__).parent


def test_all_names_resolve():
    for name in analysis.__all__:
        assert getattr(analysis, name) is not None, name
    assert callable(analysis.segregation)


def test_no_module_imports_the_compiled_core():
    # Static check: the parent package may import chargedem._core, analysis must not.
    files = sorted(ANALYSIS_DIR.glob("*.py"))
    assert len(files) >= 7
    for path in files:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [("." * node.level) + (node.module or "")] + [a.name for a in node.names]
            else:
                continue
            assert not any("_core" in n for n in names), f"{path.name}:{node.lineno} imports {names}"


def test_matplotlib_is_imported_lazily():
    # Compare modules loaded by the parent package with those added by chargedem.analysis,
    # in a fresh interpreter that resolves imports exactly as this one does.
    code = (
        "import sys\n"
        f"sys.path[:] = {sys.path!r}\n"
        "import chargedem\n"
        "before = set(sys.modules)\n"
        "import chargedem.analysis\n"
        "added = set(sys.modules) - before\n"
        "print(','.join(sorted(m for m in added if m.split('.')[0] == 'matplotlib')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
