"""``python -m infodist.train [method=M] [env=E] [key=value ...]``: one training job.

With no arguments: plain PPO ("sparse") on the 2-room task ``multiroom_n2``.
"""

from __future__ import annotations

import sys

if __name__ == "__main__":
    from infodist.worker_server import population_sweep, start_worker_server

    if population_sweep(sys.argv[1:]):
        # before this process imports torch: the workers' server imports on the other core
        start_worker_server()

import hydra  # noqa: E402 (after the fork server's start)
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from infodist.config import register_schema, validate  # noqa: E402
from infodist.errors import InfodistError  # noqa: E402
from infodist.runs.keys import run_name  # noqa: E402

OmegaConf.register_new_resolver("infodist.run_name", run_name, replace=True)
register_schema()


def run(cfg: DictConfig) -> dict:
    """Run the job a composed config describes and return its summary. The config's values
    are checked first, so a bad one is refused before torch and the trainer are imported."""
    validate(cfg)
    from infodist.stages.curriculum import run_curriculum

    return run_curriculum(cfg)


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    try:
        summary = run(cfg)
    except InfodistError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    print(summary_line(summary), flush=True)
    return summary.get("final_success")


def summary_line(summary: dict) -> str:
    """The one line a finished job prints (sweep logs are grepped for it)."""
    return "summary: " + ", ".join(
        f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in summary.items()
    )


#: Launcher presets and the Hydra plugin (and pip extra) each needs.
LAUNCHER_PLUGINS = {
    "local": ("hydra_plugins.hydra_joblib_launcher", "sweep"),
    "joblib": ("hydra_plugins.hydra_joblib_launcher", "sweep"),
    "slurm": ("hydra_plugins.hydra_submitit_launcher", "sweep"),
    "submitit_local": ("hydra_plugins.hydra_submitit_launcher", "sweep"),
    "submitit_slurm": ("hydra_plugins.hydra_submitit_launcher", "sweep"),
    "population": ("hydra_plugins.infodist_population", None),
}


def check_launcher(argv: list[str]) -> None:
    """Name the pip extra a launcher preset needs, instead of Hydra's "Could not load"."""
    import importlib.util

    for arg in argv:
        key, _, value = arg.partition("=")
        if key.lstrip("+") != "hydra/launcher" or value not in LAUNCHER_PLUGINS:
            continue
        module, extra = LAUNCHER_PLUGINS[value]
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            print(
                f"error: hydra/launcher={value} needs the Hydra launcher plugin {module}; "
                + (
                    f'install it with: pip install -e ".[{extra}]"'
                    if extra
                    else "reinstall infodist (pip install -e .), which ships it"
                ),
                file=sys.stderr,
            )
            sys.exit(2)


if __name__ == "__main__":
    check_launcher(sys.argv[1:])
    main()
