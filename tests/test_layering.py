"""The package's layering, read from the source with :mod:`ast` (nothing is imported): ``rsac_rl.analysis`` reads
finished runs and sits on top, so only the console scripts (``rsac_rl.cli``) import it; nothing imports
``rsac_rl.cli``; the evaluation scores any checkpoint without training or algorithm code. Every import counts,
also one inside a function (the trainer's ``plot_paths`` import was one, issue #30)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "rsac_rl"

#: ``subpackage -> the subpackages that may import it`` (None: any) / that it must not import.
MAY_BE_IMPORTED_BY: dict[str, set[str]] = {"analysis": {"analysis", "cli"}, "cli": {"cli"}}
MUST_NOT_IMPORT: dict[str, set[str]] = {"evaluation": {"training", "algorithms", "analysis", "cli"}}


def module_name(path: Path, root: Path = PACKAGE) -> str:
    """``rsac_rl.evaluation.figures`` for ``rsac_rl/evaluation/figures.py`` (a package's ``__init__``: the package)."""
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(source: str, module: str, is_package: bool = False) -> set[str]:
    """Every module ``source`` (the text of ``module``) imports, anywhere in it: ``import a.b`` gives ``a.b``;
    ``from a import b`` gives ``a`` and ``a.b`` (``b`` may be a submodule); relative imports are resolved."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[: len(module.split(".")) - node.level + (1 if is_package else 0)]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            found.add(origin)
            found |= {f"{origin}.{alias.name}" for alias in node.names}
    return found


def subpackage(module: str) -> str | None:
    """``evaluation`` for ``rsac_rl.evaluation.figures``; None for a top-level module or outside ``rsac_rl``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "rsac_rl" and (PACKAGE / parts[1]).is_dir() else None


def violations(files: dict[str, tuple[str, bool]]) -> list[str]:
    """The broken rules among ``files`` (``module -> (source, is_package)``), as ``"a imports b"`` lines."""
    out = []
    for module, (source, is_package) in sorted(files.items()):
        own = subpackage(module)
        for target in sorted({subpackage(m) for m in imported_modules(source, module, is_package)} - {None}):
            allowed = MAY_BE_IMPORTED_BY.get(target)
            if (allowed is not None and own not in allowed) or target in MUST_NOT_IMPORT.get(own or "", ()):
                out.append(f"{module} imports rsac_rl.{target}")
    return out


def package_sources() -> dict[str, tuple[str, bool]]:
    """``module -> (source, is_package)`` of every module of ``rsac_rl``."""
    return {module_name(p): (p.read_text(), p.name == "__init__.py") for p in sorted(PACKAGE.rglob("*.py"))}


def test_nothing_below_the_analysis_or_the_clis_imports_them():
    files = package_sources()
    assert {"rsac_rl.training.trainer", "rsac_rl.evaluation.figures", "rsac_rl.analysis.figures"} <= set(files)
    assert violations(files) == []


def test_the_final_evaluation_plots_from_the_evaluation_package():
    source, _ = package_sources()["rsac_rl.training.trainer"]
    imported = imported_modules(source, "rsac_rl.training.trainer")
    assert "rsac_rl.evaluation.figures.plot_paths" in imported
    assert not [m for m in imported if m.startswith("rsac_rl.analysis")]


@pytest.mark.parametrize(
    ("module", "source", "is_package", "broken"),
    [
        ("rsac_rl.training.trainer", "def f():\n    from rsac_rl.analysis.figures import plot_paths\n", False, True),
        ("rsac_rl.training.trainer", "from rsac_rl import analysis\n", False, True),
        ("rsac_rl.evaluation.x", "import rsac_rl.training.state as s\n", False, True),
        ("rsac_rl.evaluation.x", "from ..analysis import figures\n", False, True),
        ("rsac_rl.evaluation", "from .figures import plot_paths\n", True, False),
        ("rsac_rl.envs.x", "from rsac_rl.cli.eval import main\n", False, True),
        ("rsac_rl.cli.eval", "from rsac_rl.analysis.figures import plot_path_grid\n", False, False),
        ("rsac_rl.analysis.figures", "from rsac_rl.evaluation.figures import draw_episode\n", False, False),
        ("rsac_rl.paper", "from rsac_rl.analysis import report\n", False, True),
    ],
)
def test_the_rules_catch_every_kind_of_import(module, source, is_package, broken):
    assert bool(violations({module: (source, is_package)})) == broken
