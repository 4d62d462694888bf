"""Architecture rules: the solver is a library that never imports the GUI."""

import ast
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
GUI = ("viser", "plotly", "explorer")


def test_solver_sources_never_import_the_gui():
    offenders = []
    for path in sorted((ROOT / "solver").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            offenders += [f"{path.relative_to(ROOT)}:{node.lineno} imports {n}"
                          for n in names if n.split(".")[0] in GUI]
    assert not offenders, offenders
    # the check itself sees imports (a rule that cannot fail is no rule)
    assert any(isinstance(n, ast.Import) for n in ast.walk(ast.parse("import viser")))


def test_running_the_solver_loads_no_gui_module():
    code = (
        "import sys, solver\n"
        "d = solver.load('assets/two_disk_shaft.toml')\n"
        "r = solver.simulate(d, duration=0.001)\n"
        "solver.modes(d); solver.spectrum(r['shaft.torque'], r.output_step)\n"
        "import solver.cli, solver.campbell_diagram\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {GUI!r}]\n"
        "assert not bad, bad\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
