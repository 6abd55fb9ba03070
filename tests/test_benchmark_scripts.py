"""Every ``benchmarks/*.py`` script imports (``make bench`` runs them all; an import broken by a refactor, as
``rl_phase.py``'s ``validate`` was by the configs split, would otherwise surface only there)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).parents[1] / "benchmarks"


@pytest.mark.parametrize("script", sorted(BENCHMARKS.glob("*.py")), ids=lambda p: p.name)
def test_benchmark_script_imports(script: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(BENCHMARKS))  # scripts import their siblings (paper_reuse, ...)
    spec = importlib.util.spec_from_file_location(f"bench_{script.stem}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # module level only: each script's work is behind __main__
    if '__name__ == "__main__"' in script.read_text():  # a script, not a helper module (numpy_field_env)
        assert callable(getattr(module, "main", None)), f"{script.name} has no main()"
    sys.modules.pop(f"bench_{script.stem}", None)
