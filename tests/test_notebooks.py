"""The notebooks in ``notebooks/``: committed without outputs, and each runs end to end in its demo mode
(``sweep_results.ipynb``: the committed real demo sweep ``tests/data/demo_sweep``).

Every notebook is executed with nbclient in a kernel of *this* interpreter (a kernelspec written to a temp
dir and put first on ``JUPYTER_PATH``, so a user-level ``python3`` kernel pointing at another Python cannot
be picked up), with ``OUT_DIR`` (where a notebook has that parameter) set to a temp dir the way papermill
injects parameters: a cell after the one tagged ``parameters``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))
KERNEL = "rsac-rl-test-python"
#: Each notebook must run within this many seconds here (2 CPU cores); CI budget.
BUDGET_S = 60.0
#: The parameter every notebook documents (papermill-style) and its demo default.
MAIN_PARAMETER = {
    "bring_your_own_field.ipynb": "FIELD",
    "explore_trajectories.ipynb": "RUN_DIR",
    "sweep_results.ipynb": "SWEEP_DIR",
}


@pytest.fixture
def kernel_env(tmp_path, monkeypatch) -> str:
    """A kernelspec named :data:`KERNEL` that runs ``sys.executable``; returns its name."""
    spec = tmp_path / "jupyter" / "kernels" / KERNEL
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    (spec / "kernel.json").write_text(json.dumps({"argv": argv, "display_name": KERNEL, "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    return KERNEL


def _parameters_index(nb) -> int:
    tagged = [i for i, c in enumerate(nb.cells) if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(tagged) == 1, "exactly one cell tagged 'parameters'"
    return tagged[0]


def test_there_are_notebooks():
    assert {p.name for p in NOTEBOOKS} >= set(MAIN_PARAMETER)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_notebooks_are_stripped(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"cell {i} has outputs"
            assert cell.execution_count is None, f"cell {i} has an execution count"
    params = nb.cells[_parameters_index(nb)]
    name = MAIN_PARAMETER.get(path.name)
    if name is not None:
        assert f"{name} = None" in params.source


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_end_to_end(path, tmp_path, kernel_env):
    nb = nbformat.read(path, as_version=4)
    i = _parameters_index(nb)
    injected = ["import sys as _sys", "KERNEL_PYTHON = _sys.executable"]
    if "OUT_DIR" in nb.cells[i].source:
        injected.append(f"OUT_DIR = {str(tmp_path / 'out')!r}")
    cell = nbformat.v4.new_code_cell("\n".join(injected))
    cell.metadata["tags"] = ["injected-parameters"]
    nb.cells.insert(i + 1, cell)
    nb.cells.append(nbformat.v4.new_code_cell("print(KERNEL_PYTHON)"))
    client = nbclient.NotebookClient(
        nb, timeout=300, kernel_name=kernel_env, resources={"metadata": {"path": str(tmp_path)}}
    )
    t0 = time.perf_counter()
    client.execute()
    wall = time.perf_counter() - t0
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    assert nb.cells[-1].outputs[0]["text"].strip() == sys.executable  # the kernel ran this interpreter
    images = sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert images >= 5, f"only {images} figures"
    assert wall < BUDGET_S, f"{path.name} took {wall:.1f} s (budget {BUDGET_S:.0f} s)"
