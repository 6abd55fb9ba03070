"""The experiment registry (``rsac_rl/experiments.py``): it names every ``conf/experiment/`` file, ``make paper``
reads its grids and table options from it, and the shared config files compose as the experiments assume."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from rsac_rl import experiments, paper
from rsac_rl.analysis.report_experiments import EXPERIMENT_TITLES
from rsac_rl.compose import composer
from rsac_rl.configs import conf_dir

ROOT = Path(__file__).resolve().parents[1]
#: ``make paper``'s tables as the Makefile wrote them by hand before the registry (``TABLES_<grid>``).
TABLES = {
    "nstep": "--group arm --reference n_step=5",
    "ablation": "--group arm --reference full",
    "expert_quality": f"--expert-json {experiments.EXPERT_JSON}",
    "mechanisms_headings": f"--group arm --reference full --expert-json {experiments.EXPERT_JSON}",
    "ablation_dynamic": "--group arm --reference full",
    "ablation_no_expert": "--group arm --reference full",
    "ablation_generalist": "--group arm --reference full --row random",
}


def test_the_registry_names_every_experiment_file_once():
    names = [e.name for e in experiments.EXPERIMENTS]
    assert sorted(names) == sorted(p.stem for p in (conf_dir() / "experiment").glob("*.yaml"))
    assert len(set(names)) == len(names) and len(set(experiments.PAPER_GRIDS)) == 10
    assert set(experiments.PAPER_GRIDS) <= set(names)
    for name in names:  # the tag its runs carry is the file's name
        assert OmegaConf.load(conf_dir() / "experiment" / f"{name}.yaml").experiment == name
    assert not experiments.get("generalist_fields").paper and experiments.get("ablation").paper
    assert EXPERIMENT_TITLES == experiments.titles() and list(EXPERIMENT_TITLES)[:2] == ["paper_static", "compare"]
    with pytest.raises(KeyError, match="no experiment 'nope'"):
        experiments.get("nope")


def test_table_options_are_what_make_paper_passed_before():
    assert experiments.table_grids() == list(TABLES)
    assert {g: " ".join(experiments.get(g).table_args()) for g in experiments.table_grids()} == TABLES
    assert experiments.get("paper_static").table_args() == []
    assert (ROOT / experiments.EXPERT_JSON).is_file()


def test_sweep_axes_and_jobs():
    targets = ",".join(f"[{x},{y}]" for x, y in paper.TARGETS)
    for grid in ("paper_static", "paper_dynamic"):
        assert experiments.sweep_axes(grid) == {"env.target": targets, "seed": "0,1,2,3,4"}
    assert all(experiments.sweep_axes(g)["seed"] == "0,1,2,3,4" for g in experiments.PAPER_GRIDS)
    assert sum(len(experiments.jobs(g)) for g in experiments.PAPER_GRIDS) == 230
    assert experiments.jobs("nstep")[0] == ["+experiment=nstep", "algo.n_step=1", "seed=0"]
    assert experiments.jobs("generalist_fields") == [["+experiment=generalist_fields"]]


def test_shared_config_files_compose_into_the_experiments():
    """``conf/grid/base_12k.yaml`` (9 paper grids, issue 29's 3) and ``conf/targets/paper7_random.yaml``."""
    with composer(hydra=True) as compose:
        cfgs = {e.name: compose([f"+experiment={e.name}"]) for e in experiments.EXPERIMENTS}
    for name, cfg in cfgs.items():
        assert cfg.experiment == name
        params = cfg.hydra.sweeper.params
        assert ({} if params is None else {k: str(v) for k, v in params.items()}) == experiments.sweep_axes(name)
    base = [n for n, c in cfgs.items() if c.collector.total_frames == 12000 and c.eval.pretrained]
    steering = {"unicycle", "ackermann", "robust"}  # issue 29's grids
    assert sorted(base) == sorted((set(experiments.PAPER_GRIDS) - {"ablation_no_expert"}) | steering)
    paper7 = [*([x, y] for x, y in paper.TARGETS), "random"]
    for name in ("generalist", "ablation_generalist"):
        ev = OmegaConf.to_container(cfgs[name].eval, resolve=True)
        assert (ev["targets"], ev["start"], ev["random_episodes"]) == (paper7, [0, 0], 500)


def test_cli(capsys):
    assert experiments.main(["grids"]) == 0
    assert capsys.readouterr().out == " ".join(experiments.PAPER_GRIDS) + "\n"
    experiments.main(["table-args", "ablation_generalist"])
    assert capsys.readouterr().out == TABLES["ablation_generalist"] + "\n"
    experiments.main(["list"])
    assert len(capsys.readouterr().out.splitlines()) == len(experiments.EXPERIMENTS)
    with pytest.raises(SystemExit) as e:
        experiments.main(["jobs", "nope"])
    assert e.value.code == 2


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_make_paper_runs_the_registrys_grids_and_tables():
    """``make -n paper`` (prints, runs nothing) asks the registry through ``python -m rsac_rl.experiments``."""
    cli = f"EXPERIMENTS={sys.executable} -m rsac_rl.experiments"
    p = subprocess.run(["make", "-n", "paper", cli], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert f"for g in {' '.join(experiments.PAPER_GRIDS)}; do" in p.stdout
    for grid, args in TABLES.items():
        assert f"multirun/paper/{grid} {args} --markdown report/before_after_{grid}.md" in p.stdout
    assert "rsac-report " + " ".join(f"multirun/paper/{g}" for g in experiments.PAPER_GRIDS) in p.stdout
