"""The sweep paths a researcher scales out with: submitit (as on Slurm), the presets."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from infodist.train import check_launcher
from tests.conftest import ROOT, TINY, run_module


@pytest.mark.slow  # ~15-25 s: make test-slow (the 10-minute budget of make test)
def test_a_two_job_sweep_through_submitit_local(tmp_path):
    """submitit's local executor pickles and runs each job exactly as its Slurm one does."""
    sweep = tmp_path / "multirun"
    overrides = [o for o in TINY if not o.startswith("progress")]
    done = run_module(
        "infodist.train",
        "-m",
        "hydra/launcher=submitit_local",
        f"hydra.sweep.dir={sweep}",
        "hydra.launcher.timeout_min=5",
        "seed=0,1",
        *overrides,
        "progress=off",
        f"cache_dir={tmp_path / 'cache'}",
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    summaries = sorted(sweep.glob("**/summary.json"))
    assert [json.loads(p.read_text())["seed"] for p in summaries] == [0, 1]
    assert all(json.loads(p.read_text())["frames"] == 256 for p in summaries)


def test_slurm_preset_composes_with_its_documented_overrides():
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(
            "config",
            overrides=[
                "hydra/launcher=slurm",
                "hydra.launcher.partition=cpu",
                "hydra.launcher.cpus_per_task=4",
                "hydra.launcher.mem_gb=16",
                "hydra.launcher.timeout_min=120",
                "+sweep=paper",
            ],
            return_hydra_config=True,
        )
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("SlurmLauncher")
    assert (launcher.partition, launcher.cpus_per_task, launcher.mem_gb) == ("cpu", 4, 16)
    assert launcher.timeout_min == 120


def test_missing_launcher_plugin_names_the_extra(monkeypatch, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name.startswith("hydra_plugins.") else real(name, *a),
    )
    with pytest.raises(SystemExit) as exit_info:
        check_launcher(["-m", "hydra/launcher=local", "seed=0,1"])
    assert exit_info.value.code == 2
    assert 'pip install -e ".[sweep]"' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        check_launcher(["-m", "hydra/launcher=population"])
    assert "reinstall infodist (pip install -e .)" in capsys.readouterr().err
    check_launcher(["seed=0"])  # no launcher asked for: nothing to check


def test_the_study_sweep_varies_seeds_slowest_over_every_method():
    """An interrupted study must hold whole rounds of (method, target) cells."""
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["+sweep=study"], return_hydra_config=True)
    params = cfg.hydra.sweeper.params
    assert list(params) == ["seed", "env", "method"]
    assert params.seed == "0,1,2,3,4"
    methods = set(params.method.split(","))
    assert methods == {
        "infodist",
        "infodist_control",
        "sparse",
        "explore",
        "distill",
        "capacity",
        "random",
    }
    assert set(cfg.curriculum.transfer_budgets) >= set(params.env.split(","))


def test_study_cpu_time_charges_a_population_run_its_share_of_the_core(tmp_path):
    from scripts import study_cpu_time

    def summary(name: str, **fields) -> Path:
        path = tmp_path / name / "summary.json"
        path.parent.mkdir(parents=True)
        path.write_text(
            json.dumps({"wall_time_s": 700.0, "setup_time_s": 1.0, "frames": 7000, **fields})
        )
        return path.parent  # a run directory, as the script globs them

    alone, pooled = summary("alone"), summary("pooled", population=7)
    assert study_cpu_time.stage_seconds(alone) == 701.0
    assert study_cpu_time.stage_seconds(pooled) == 101.0  # 700 s shared by 7 runs
    modes = study_cpu_time.transfer_modes([alone, pooled])
    assert modes == {"alone": (1, 701.0, 7000), "population of 7": (1, 101.0, 7000)}


def test_study_cpu_time_of_an_export_counts_each_stage_once(tmp_path, capsys):
    from scripts import study_cpu_time

    def summary(name: str, **fields) -> None:
        path = tmp_path / name / "summary.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps({"wall_time_s": 3599.0, "setup_time_s": 1.0, **fields}))

    summary("sparse/source/seed0", frames=200_000)
    summary("sparse/multiroom_key/r0/seed0", frames=400_000, population=2)
    summary("infodist/multiroom_key/r0/seed0", frames=400_000, population=2)
    study_cpu_time.main(tmp_path)  # no sources.json: an export (infodist.runs.export)
    out = capsys.readouterr().out
    assert "source stages: 1 runs, 1.00 CPU-hours" in out
    assert "transfer jobs: 2 runs, 1.00 CPU-hours" in out  # two halves of one core-hour
    assert "total: 2.00 CPU-hours" in out
