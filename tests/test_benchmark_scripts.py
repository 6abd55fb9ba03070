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


def test_bc_fit_row_stats_by_hand() -> None:
    """bc_fit's disagreement shares, by hand: one row on the label, one at 90 degrees, one reversed."""
    import torch

    row_stats = load_benchmark(BENCHMARKS / "bc_fit.py").row_stats
    label = torch.tensor([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    action = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [0.0, 1.0]])
    keep = torch.tensor([True, True, True, False])
    # squared errors 0, 2, 4 (mean 2); cosines 1, 0, -1: two below 0.9, one below 0
    assert row_stats(action, label, keep) == {"rows": 3, "mse": 2.0, "cos_lt_0.9": 0.6667, "cos_lt_0": 0.3333}
    assert row_stats(action, label, torch.zeros(4, dtype=torch.bool)) == {"rows": 0}


def test_bc_arms_pairs_rows_and_averages_seeds() -> None:
    """bc_arms' paired differences skip the trained-field rows and average over seeds."""
    bc_arms = load_benchmark(BENCHMARKS / "bc_arms.py")
    one = {"success_rate": 0.5, "collision_rate": 0.1, "stuck_rate": 0.4, "spl": 0.5}
    two = {"success_rate": 0.7, "collision_rate": 0.0, "stuck_rate": 0.3, "spl": 0.6}
    base = {"held_out/farmyard/static": one, "trained/farmyard/static": one}
    arm = {"held_out/farmyard/static": two, "trained/farmyard/static": two, "shipped/orchard/static": two}
    diff = bc_arms.minus(arm, base)
    assert diff == {
        "held_out/farmyard/static": {"success_rate": 0.2, "collision_rate": -0.1, "stuck_rate": -0.1, "spl": 0.1}
    }
    zero = {"held_out/farmyard/static": dict.fromkeys(bc_arms.KEYS, 0.0)}
    assert bc_arms.mean_of([diff, zero])["held_out/farmyard/static"]["success_rate"] == 0.1
    assert bc_arms.trained_gap({"trained/farmyard/static": two, "held_out/farmyard/static": one}) == {"farmyard": 0.2}
