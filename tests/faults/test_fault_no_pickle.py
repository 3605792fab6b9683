"""No pickle on any path that reads a file or a message: the project's own source, checked by its syntax.

An AST scan of every Python file of the project outside tests/ (the tests build hostile pickles on
purpose): no import of a pickle-family module, no `torch.load` without `weights_only=True`, no
`np.load`/`numpy.load` with `allow_pickle=True`, no `yaml.load`/`unsafe_load`/`full_load` (yaml.safe_load
only), no pandas `read_pickle`. Comments and docstrings that mention pickle are fine (they are not code).
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SKIP_DIRS = {".venv", ".git", "build", "install", "log", "tests", "__pycache__", "node_modules"}
PICKLE_MODULES = {"pickle", "cPickle", "_pickle", "dill", "cloudpickle", "shelve", "marshal", "joblib"}


def project_sources() -> list[Path]:
    out = []
    for path in REPO.rglob("*.py"):
        rel = path.relative_to(REPO)
        if SKIP_DIRS & set(rel.parts[:-1]) or rel.parts[0] == "tests":
            continue
        out.append(path)
    return sorted(out)


def _kw(call: ast.Call, name: str) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def _dotted(node: ast.expr) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    return ""


def violations(source: str, where: str) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(source, where)):
        if isinstance(node, ast.Import):
            found += [
                f"{where}:{node.lineno}: import {a.name}"
                for a in node.names
                if a.name.split(".")[0] in PICKLE_MODULES
            ]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PICKLE_MODULES:
            found.append(f"{where}:{node.lineno}: from {node.module} import ...")
        elif isinstance(node, ast.Call):
            name = _dotted(node.func)
            tail = name.rsplit(".", 1)[-1]
            if name.endswith("torch.load"):
                wo = _kw(node, "weights_only")
                if not (isinstance(wo, ast.Constant) and wo.value is True):
                    found.append(f"{where}:{node.lineno}: {name}( without weights_only=True")
            elif name in ("np.load", "numpy.load"):
                ap = _kw(node, "allow_pickle")
                if ap is not None and not (isinstance(ap, ast.Constant) and ap.value is False):
                    found.append(f"{where}:{node.lineno}: {name}( with allow_pickle")
            elif name in ("yaml.load", "yaml.unsafe_load", "yaml.full_load", "yaml.load_all"):
                found.append(f"{where}:{node.lineno}: {name}( (use yaml.safe_load)")
            elif tail == "read_pickle":
                found.append(f"{where}:{node.lineno}: {name}(")
    return found


def test_the_scan_finds_what_it_looks_for() -> None:
    bad = (
        "import pickle\nfrom dill import loads\nimport torch\nx = torch.load(f)\n"
        "y = torch.load(f, weights_only=False)\nz = np.load(f, allow_pickle=True)\nyaml.load(s)\n"
        "pd.read_pickle(p)\n"
    )
    assert len(violations(bad, "bad.py")) == 7, violations(bad, "bad.py")
    good = "torch.load(f, weights_only=True)\nnp.load(f)\nyaml.safe_load(s)\n'''never pickle'''\n"
    assert violations(good, "good.py") == []


def test_no_pickle_on_any_path_that_reads_a_file_or_a_message() -> None:
    files = project_sources()
    assert len(files) > 30 and any(p.name == "checkpoint.py" for p in files)  # the scan sees the project
    found = [v for p in files for v in violations(p.read_text(), str(p.relative_to(REPO)))]
    assert not found, "\n".join(found)
