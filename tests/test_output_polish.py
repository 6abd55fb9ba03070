"""What a newcomer sees (issue 26's rough edges of output and metrics): a tiny ``rsac-train`` whose output
is captured (not a terminal) prints no progress bar, none of tqdm's escape codes and none of the three
known third-party warnings; progress bars draw one at a time; the metrics say which optimum they mean,
average over the same episodes or say so, name touching the boundary so it cannot read as an ending, and
the report's caption names the colours the figures draw."""

from __future__ import annotations

import json
import os
import re
import subprocess as sp
import threading
from pathlib import Path

import pytest
import torch
from smoke import BIN, tiny
from tensordict import TensorDict

from rsac_rl import progress
from rsac_rl.analysis.episodes import OUTCOME_COLORS, OUTCOMES, outcome_legend
from rsac_rl.evaluation.evaluate import write_eval_json
from rsac_rl.evaluation.metrics import METRIC_DEFINITIONS, summarize

ROOT = Path(__file__).resolve().parent.parent
#: one xdist worker runs this module (``make test`` uses ``--dist loadgroup``): the tiny run below once, not per worker
pytestmark = pytest.mark.xdist_group("output_polish")

#: The three third-party warnings issue 26 saw in every training run, and who avoids or filters each.
UPDATER_WARNING = "Updated already initialized."  # TorchRL's TargetNetUpdater.init_ called a second time
NUMPY_WARNING = "__array__ implementation doesn't accept a copy keyword"  # via TorchRL's PrioritizedSampler
BATCH_WARNING = "Got conflicting batch_sizes"  # a replay built with one batch size, sampled with another


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> str:
    """stdout + stderr of a real tiny ``rsac-train`` process with both streams captured (pipes, no terminal),
    in the environment a newcomer has: no ``RL_WARNINGS`` / ``RL_LOGGING_LEVEL`` / ``RSAC_PROGRESS``.
    A process (~15 s), not :func:`~smoke.run_cli`: pytest's own warning capture and filters would hide what
    a user sees."""
    run = tmp_path_factory.mktemp("polish") / "run"
    env = {k: v for k, v in os.environ.items() if k not in ("RL_WARNINGS", "RL_LOGGING_LEVEL", progress.ENV_VAR)}
    env |= {"OMP_NUM_THREADS": "1", "PYTHONWARNINGS": ""}
    args = [str(BIN / "rsac-train"), *tiny(collector__total_frames=128), f"hydra.run.dir={run}"]
    p = sp.run(args, capture_output=True, text=True, env=env, cwd=run.parent, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert json.loads((run / "eval.json").read_text())["env_frames"] == 128
    return p.stdout + p.stderr


def test_captured_training_output_has_no_progress_bar_and_no_escape_codes(tiny_run):
    assert "\x1b[A" not in tiny_run and "\r" not in tiny_run  # tqdm's cursor-up and carriage return
    for desc in ("expert demos", "pretrain actor", "pretrain critic", "train:"):
        assert desc not in tiny_run, desc
    assert not re.search(r"\d+%\|", tiny_run)  # a bar's "40%|████"


def test_training_prints_no_numpy_array_copy_warning(tiny_run):
    """Filtered (known noise: TorchRL's sampler hands numpy a torch index), by message and module."""
    assert NUMPY_WARNING not in tiny_run


def test_training_prints_no_target_updater_warning(tiny_run):
    assert UPDATER_WARNING not in tiny_run


def test_training_prints_no_replay_batch_size_warning(tiny_run):
    assert BATCH_WARNING not in tiny_run


def test_every_progress_bar_of_the_library_is_the_shared_helper():
    """tqdm is used through :func:`rsac_rl.progress.progress_bar` only (its rules hold for every bar)."""
    users = [
        p.relative_to(ROOT).as_posix()
        for p in (ROOT / "rsac_rl").rglob("*.py")
        if p.name != "progress.py" and re.search(r"^\s*(from tqdm|import tqdm)", p.read_text(), re.M)
    ]
    assert users == []


def test_progress_bars_draw_one_at_a_time_in_the_main_thread_only(monkeypatch):
    monkeypatch.setenv(progress.ENV_VAR, "1")  # draw although pytest's stderr is no terminal
    outer = progress.progress_bar(total=3, desc="outer")
    assert not outer.disable
    inner = progress.progress_bar(range(2), desc="inner")  # opened while outer draws: silent
    assert inner.disable and list(inner) == [0, 1]
    seen = []
    worker = threading.Thread(target=lambda: seen.append(progress.progress_bar(total=1, desc="thread").disable))
    worker.start()
    worker.join()
    assert seen == [True]  # another thread never draws
    outer.close()
    after = progress.progress_bar(range(1), desc="after")  # the slot is free again
    assert not after.disable
    list(after)  # iterating to the end closes it
    third = progress.progress_bar(total=1, desc="third")
    outer.close()  # a second close of a closed bar (tqdm's __del__ does one) frees no other bar's slot
    assert not third.disable and progress.progress_bar(total=1, desc="fourth").disable
    third.close()
    assert progress.progress_bar(total=1, desc="off", enabled=False).disable  # the caller's switch
    assert not progress._open  # every drawing bar closed
    monkeypatch.setenv(progress.ENV_VAR, "0")
    assert progress.progress_bar(total=1, desc="env off").disable
    monkeypatch.delenv(progress.ENV_VAR)
    assert not progress.bars_wanted()  # pytest captures stderr: no terminal, no bars


def _episodes(success: list[bool], path: list[float], boundary: list[bool]) -> TensorDict:
    n = len(success)
    s = torch.tensor(success)
    return TensorDict(
        {
            "target": torch.full((n, 2), 100.0),
            "positions": torch.zeros(n, 3, 2),
            "success": s,
            "collision": torch.zeros(n, dtype=torch.bool),
            "out_of_field": torch.tensor(boundary),
            "timeout": ~s,
            "path_length": torch.tensor(path),
            "steps": torch.full((n,), 20),
            "reward_sum": torch.zeros(n),
        },
        batch_size=[n],
    )


def test_path_means_over_the_same_episodes_by_hand():
    """Random targets: the short episodes succeed, the long one times out. ``mean_path_length`` (successes)
    is below ``optimal_path_length`` (every episode with a path), which reads as shorter than optimal;
    ``optimal_path_length_success`` is the optimum over the episodes the path and the ratio average."""
    res = _episodes([True, True, False], [110.0, 330.0, 40.0], [False, False, False])
    row = summarize(res, torch.tensor([100.0, 300.0, 800.0]))
    assert row["mean_path_length"] == pytest.approx((110 + 330) / 2, abs=1e-4)  # 220
    assert row["optimal_path_length"] == pytest.approx((100 + 300 + 800) / 3, abs=1e-4)  # 400: all episodes
    assert row["optimal_path_length_success"] == pytest.approx((100 + 300) / 2, abs=1e-4)  # 200: same as path
    assert row["mean_path_length"] >= row["optimal_path_length_success"]
    assert row["optimality_ratio"] == pytest.approx((1.1 + 1.1) / 2, abs=1e-4)  # unchanged: mean of ratios
    assert row["spl"] == pytest.approx((1 / 1.1 + 1 / 1.1 + 0) / 3, abs=1e-4)


def test_touching_the_boundary_is_named_so_it_cannot_read_as_an_ending():
    """A shielded random policy: every episode times out, every robot pushed against the boundary."""
    row = summarize(_episodes([False] * 4, [50.0] * 4, [True] * 4), torch.full((4,), 300.0))
    endings = ("success_rate", "collision_rate", "timeout_rate")
    assert sum(row[k] for k in endings) == 1.0 and row["timeout_rate"] == 1.0
    assert row["touched_boundary_rate"] == 1.0 == row["out_of_field_rate"]  # the old key stays, same number
    keys = list(row)
    assert max(keys.index(k) for k in endings) < keys.index("touched_boundary_rate")  # endings come first
    assert "not an ending" in METRIC_DEFINITIONS["touched_boundary_rate"]


def test_eval_json_defines_every_metric_and_names_the_goal_disk(tmp_path):
    row = summarize(_episodes([True, False], [110.0, 10.0], [True, False]), torch.tensor([100.0, 200.0]))
    out = write_eval_json({"targets": {"500,500": {**row, "target": [500.0, 500.0]}}}, tmp_path / "eval.json")
    saved = json.loads((tmp_path / "eval.json").read_text())
    assert saved == json.loads(json.dumps(out)) and set(saved["targets"]["500,500"]) <= set(saved["definitions"])
    assert "goal disk" in saved["definitions"]["optimal_path_length"]
    assert "not to the target point" in saved["definitions"]["optimal_path_length"]
    assert "same number as touched_boundary_rate" in saved["definitions"]["out_of_field_rate"]


def test_path_caption_names_the_colours_the_figures_draw():
    from matplotlib.figure import Figure

    from rsac_rl.analysis.figures import draw_episode
    from rsac_rl.analysis.report import _paths_lines

    legend = outcome_legend()
    for outcome in OUTCOMES:  # each outcome's colour, as the figures draw it, is named in the caption
        assert f"{OUTCOME_COLORS[outcome].removeprefix('tab:')}: " in legend, outcome
    assert "orange: timed out" in legend and "red: collided" in legend

    class Sec:
        dynamic = False

    caption = " ".join(_paths_lines(Sec(), "paths.png"))
    assert legend in caption and "red: did not" not in caption
    res = _episodes([False], [10.0], [False])  # a time-out
    res["start"], res["obstacles_start"] = torch.zeros(1, 2), torch.zeros(1, 0, 4)
    res["obstacles_end"] = res["obstacles_start"]
    ax = Figure().add_subplot()
    draw_episode(ax, res, 0, optimum=False)
    assert ax.lines[0].get_color() == OUTCOME_COLORS["timeout"] == "tab:orange"
