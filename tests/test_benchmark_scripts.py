"""Every ``benchmarks/*.py`` script imports (``make bench`` runs them all; an import broken by a refactor, as
``rl_phase.py``'s ``validate`` was by the configs split, would otherwise surface only there)."""

from __future__ import annotations

from pathlib import Path

import pytest
from fixtures.scripts import BENCHMARKS, load_benchmark


@pytest.mark.parametrize("script", sorted(BENCHMARKS.glob("*.py")), ids=lambda p: p.name)
def test_benchmark_script_imports(script: Path) -> None:
    module = load_benchmark(script)  # module level only: each script's work is behind __main__
    if '__name__ == "__main__"' in script.read_text():  # a script, not a helper module (numpy_field_env)
        assert callable(getattr(module, "main", None)), f"{script.name} has no main()"
