"""The import contracts of pyproject.toml ([tool.importlinter]) hold, and they bite.

`lint-imports` (import-linter's command) runs on the tree and must pass. To show that the
contracts catch what they are for, the packages are copied to a temporary folder, forbidden
imports are written into the copy, and `lint-imports` run there must fail and name them.
Every module of ``companion.planning`` must also import on its own, in a fresh interpreter.
"""

from __future__ import annotations

import os
import pkgutil
import shutil
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = ROOT / "pyproject.toml"

# module written into the copy -> the module it imports, which a contract forbids
WRONG_IMPORTS = {
    "firmware_sitl/_wrong.py": "companion.planner",  # the SITL knows no companion
    "firmware_sitl/mavlink/_wrong.py": "gcs.app",  # nor any GCS
    "companion/_wrong.py": "gcs.telemetry.hub",  # the companion knows no GCS
    "ecoswarm_common/_wrong.py": "firmware_sitl.transport",  # the bottom knows no service
    "gcs/_wrong.py": "ecoswarm.faultproxy",  # services know no harness
    "companion/planning/_wrong_cycle.py": "companion.planning.registry",
}
# and the imports that close a circle: scenario (types) back up to the registry; the flight
# modes back up to the vehicle that composes them (vehicle -> modes -> vehicle)
CYCLE_EDITS = {
    "companion/planning/scenario.py": "import companion.planning._wrong_cycle",
    "firmware_sitl/modes.py": "import firmware_sitl.vehicle",
}


def _root_packages() -> list[str]:
    return tomllib.loads(PYPROJECT.read_text())["tool"]["importlinter"]["root_packages"]


def _lint_imports(root: Path) -> subprocess.CompletedProcess:
    """`lint-imports` on the packages under ``root`` with ``root``'s pyproject.toml."""
    return subprocess.run(
        [sys.executable, "-c", "from importlinter.cli import lint_imports_command as c; c()",
         "--no-cache", "--config", "pyproject.toml"],
        cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
        capture_output=True, text=True, timeout=300)


def test_contracts_are_kept() -> None:
    run = _lint_imports(ROOT)
    assert run.returncode == 0, run.stdout + run.stderr


def test_a_forbidden_import_breaks_the_contracts(tmp_path: Path) -> None:
    for package in _root_packages():
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for module, imported in WRONG_IMPORTS.items():
        (tmp_path / module).write_text(f'"""A deliberately wrong import."""\nimport {imported}\n')
    for path, line in CYCLE_EDITS.items():
        target = tmp_path / path
        target.write_text(target.read_text() + f"\n{line}  # deliberately wrong\n")
    shutil.copy(PYPROJECT, tmp_path / "pyproject.toml")
    run = _lint_imports(tmp_path)
    out = run.stdout + run.stderr
    assert run.returncode != 0, out
    assert "arrows point down BROKEN" in out, out
    assert "no import circles in companion.planning BROKEN" in out, out
    assert "no import circles in firmware_sitl BROKEN" in out, out
    for module, imported in WRONG_IMPORTS.items():
        if "cycle" not in module:
            importer = module.removesuffix(".py").replace("/", ".")
            assert f"{importer} -> {imported} (l.2)" in out, out


def _planning_modules() -> list[str]:
    import companion.planning as planning

    return sorted(m.name for m in pkgutil.walk_packages(planning.__path__, "companion.planning."))


def test_each_planning_module_imports_alone() -> None:
    """In one fresh interpreter, each module is imported with every ``companion`` module
    forgotten first (third-party packages stay loaded: only our own import order matters)."""
    script = textwrap.dedent("""
        import importlib, sys
        failed = []
        for name in sys.argv[1:]:
            for loaded in [m for m in sys.modules if m.split(".")[0] == "companion"]:
                del sys.modules[loaded]
            try:
                importlib.import_module(name)
            except Exception as exc:
                failed.append(f"{name}: {type(exc).__name__}: {exc}")
        print("\\n".join(failed))
        sys.exit(1 if failed else 0)
    """)
    modules = _planning_modules()
    assert "companion.planning.registry" in modules
    run = subprocess.run([sys.executable, "-c", script, *modules], cwd=ROOT,
                         capture_output=True, text=True, timeout=600,
                         env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"})
    assert run.returncode == 0, run.stdout + run.stderr
