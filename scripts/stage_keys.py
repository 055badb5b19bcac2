"""The study's stage keys, to compare two revisions (a key that moves retrains a cached stage).

    python scripts/stage_keys.py [overrides ...] > keys.txt      (e.g. +sweep=study)

For every method x target, one line: the three source stages' keys and a hash of the
transfer's resume-comparable config (what decides its run). Runs against older revisions too
(``PYTHONPATH=OLD_CHECKOUT``), where ``comparable_config`` lived in ``infodist.loop.trainer``.
"""

from __future__ import annotations

import hashlib
import json
import sys

from omegaconf import OmegaConf

from infodist.config import compose
from infodist.stages.cache import stage_key
from infodist.stages.curriculum import source_config, transfer_config

try:
    from infodist.loop.checkpoint import comparable_config
except ImportError:  # revisions before the checkpoint schema moved
    from infodist.loop.trainer import comparable_config

METHODS = (
    "infodist",
    "infodist_control",
    "sparse",
    "explore",
    "distill",
    "capacity",
    "random",
    "dense",
    "infodist_paper",
    "sparse_matched",
)
TARGETS = (
    "multiroom_key",
    "multiroom_box",
    "multiroom_lava",
    "multiroom_n3_lava",
    "multiroom_n3",
    "multiroom_ball",
)


def main(overrides: list[str]) -> None:
    for method in METHODS:
        for env in TARGETS:
            cfg = compose([*overrides, f"method={method}", f"env={env}", "run_dir=/tmp/unused"])
            sources = (
                [stage_key(source_config(cfg, seed)) for seed in range(3)]
                if cfg.method.source_stage
                else []
            )
            transfer = transfer_config(cfg, "/src/checkpoint.pt")
            payload = comparable_config(transfer)
            payload["total_frames"] = int(transfer.total_frames)
            payload["eval"] = OmegaConf.to_container(transfer.eval, resolve=True)
            blob = json.dumps(payload, sort_keys=True, default=str).encode()
            print(method, env, *sources, "transfer", hashlib.sha256(blob).hexdigest()[:16])


if __name__ == "__main__":
    main(sys.argv[1:])
