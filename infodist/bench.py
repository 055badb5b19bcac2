"""``make bench``: env-rate ceiling vs our training loop vs torch-ac's PPO, in one run.

Every measurement runs in its own subprocess (so peak memory is its own) on the same env,
the same envs x steps per batch, epochs and minibatch size. Rates exclude start-up: the
first ``--warmup`` frames are not timed. Prints a markdown table (and writes it with
``--out``). Timing targets live here, never in the test suite.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import threading
import time
from datetime import date
from pathlib import Path
from typing import Any


# -- measurements (each runs in a child process) ---------------------------------------------
class PeakMemory:
    """Samples the summed RSS of this process tree (reading PSS from smaps would itself
    cost measurable CPU with 16 worker processes; RSS counts forked shared pages per
    process, so trees with many workers are overstated)."""

    def __init__(self, interval: float = 0.5) -> None:
        import psutil

        self._proc = psutil.Process()
        self.peak_mb = 0.0
        self._stop = threading.Event()
        self._interval = interval
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _sample(self) -> float:
        total = 0
        for proc in [self._proc, *self._proc.children(recursive=True)]:
            try:
                total += proc.memory_info().rss
            except Exception:  # a worker that just exited
                continue
        return total / 2**20

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak_mb = max(self.peak_mb, self._sample())
            self._stop.wait(self._interval)

    def stop(self) -> float:
        self.peak_mb = max(self.peak_mb, self._sample())
        self._stop.set()
        return self.peak_mb


def measure_raw(
    env: str, num_envs: int, num_workers: int, frames: int, warmup: int, fast_obs: bool = True
) -> float:
    """Random actions through the same gymnasium vector env the trainer steps: the ceiling."""
    from functools import partial

    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from infodist.envs import make_env
    from infodist.vector_env import make_gym_vector_env, random_action_rate

    if fast_obs:
        vec = make_gym_vector_env(env, num_envs, num_workers)
    else:
        fns = [partial(make_env, env, fast_obs=False)] * num_envs
        vec = SyncVectorEnv(fns, copy=False, autoreset_mode=AutoresetMode.DISABLED)
    return random_action_rate(vec, frames, warmup)


def measure_ours(
    method: str,
    env: str,
    num_envs: int,
    num_workers: int,
    frames: int,
    warmup: int,
    extra: list[str],
) -> float:
    """The full training loop (collection, GAE, PPO epochs, method hooks) of ``method``."""
    import tempfile

    from infodist.config import compose
    from infodist.trainer import Trainer

    with tempfile.TemporaryDirectory() as run_dir:
        cfg = compose(
            [
                f"method={method}",
                f"env={env}",
                f"num_envs={num_envs}",
                f"num_workers={num_workers}",
                f"total_frames={frames + warmup}",
                "eval.every_frames=0",
                "eval.episodes=1",
                "progress=false",
                f"run_dir={run_dir}",
                f"cache_dir={run_dir}/cache",
                *extra,
            ]
        )
        trainer = Trainer(cfg)
        trainer.train()
        import csv

        with open(Path(run_dir) / "metrics.csv", newline="") as handle:
            rows = [r for r in csv.DictReader(handle)]
    first = next(r for r in rows if int(r["frames"]) >= warmup)
    last = rows[-1]
    return (int(last["frames"]) - int(first["frames"])) / (
        float(last["time/wall"]) - float(first["time/wall"])
    )


def measure_peer(env: str, num_envs: int, num_steps: int, frames: int, warmup: int) -> float:
    """torch-ac's PPOAlgo (rl-starter-files' algorithm) with its own ParallelEnv."""
    import torch
    import torch_ac

    from infodist.bench_peer import TorchAcModel, preprocess_images
    from infodist.envs import make_env

    torch.set_num_threads(min(2, os.cpu_count() or 1))
    envs = [make_env(env) for _ in range(num_envs)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    model = TorchAcModel(envs[0].observation_space.shape, envs[0].action_space.n)
    algo = torch_ac.PPOAlgo(
        envs,
        model,
        num_frames_per_proc=num_steps,
        discount=0.99,
        lr=1e-3,
        gae_lambda=0.95,
        entropy_coef=0.01,
        value_loss_coef=0.5,
        max_grad_norm=0.5,
        recurrence=1,
        adam_eps=1e-8,
        clip_eps=0.2,
        epochs=4,
        batch_size=256,
        preprocess_obss=preprocess_images,
    )
    done_frames, start = 0, None
    while done_frames < frames + warmup:
        if start is None and done_frames >= warmup:
            start, done_frames = time.perf_counter(), 0
        exps, _ = algo.collect_experiences()
        algo.update_parameters(exps)
        done_frames += num_envs * num_steps
    return done_frames / (time.perf_counter() - start)


def run_child(spec: dict[str, Any]) -> None:
    """Entry point of one measurement subprocess: prints one JSON line."""
    memory = PeakMemory()
    kind = spec.pop("kind")
    if kind == "raw":
        rate = measure_raw(**spec)
    elif kind == "ours":
        rate = measure_ours(**spec)
    elif kind == "peer":
        rate = measure_peer(**spec)
    else:
        raise SystemExit(f"unknown measurement kind {kind!r}")
    print(json.dumps({"fps": rate, "peak_mb": memory.stop()}))


def measure(spec: dict[str, Any], threads: int | None = None) -> dict[str, float]:
    env = dict(os.environ, RL_WARNINGS="False", WANDB_MODE="disabled")
    proc = subprocess.run(
        [sys.executable, "-m", "infodist.bench", "--child", json.dumps(spec)],
        capture_output=True,
        text=True,
        env=env,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"measurement {spec} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# -- the table --------------------------------------------------------------------------------
#: Bench-only overrides: InfODist's demonstrations come from the exact oracle, so the timed
#: loop (proximity inference + online refits + PPO) needs no teacher to be trained first.
METHOD_EXTRAS = {"infodist": ["method.demonstrator=oracle"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="multiroom_n2")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--num-steps", type=int, default=128)
    parser.add_argument("--frames", type=int, default=61_440, help="timed frames per row")
    parser.add_argument("--warmup", type=int, default=8_192, help="untimed frames first")
    parser.add_argument("--methods", default="sparse,infodist")
    parser.add_argument("--no-peer", action="store_true", help="skip torch-ac")
    parser.add_argument("--no-scaling", action="store_true", help="skip the scaling table")
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        run_child(json.loads(args.child))
        return 0

    base = {"env": args.env, "frames": args.frames, "warmup": args.warmup}
    n = args.num_envs
    lines = [
        f"Machine: {os.cpu_count()} cores ({platform.processor() or platform.machine()}), "
        f"python {platform.python_version()}; date {date.today()}; command: "
        f"`python -m infodist.bench {' '.join(argv if argv is not None else sys.argv[1:])}`",
        "",
        f"Env `{args.env}`, {n} envs x {args.num_steps} steps per batch, 4 epochs, minibatch 256;"
        f" {args.frames} timed frames after {args.warmup} warm-up frames.",
        "",
        "| row | frames/s | ours/raw | ours/peer | peak memory (RSS of the process tree, MB) |",
        "|---|---:|---:|---:|---:|",
    ]
    raw = measure({"kind": "raw", "num_envs": n, "num_workers": 1, **base})
    raw_minigrid = measure(
        {"kind": "raw", "num_envs": n, "num_workers": 1, "fast_obs": False, **base}
    )
    peer = (
        None
        if args.no_peer
        else measure({"kind": "peer", "num_envs": n, "num_steps": args.num_steps, **base})
    )
    rows = [("raw: random actions, 1 process", raw), ("raw, minigrid's own gen_obs", raw_minigrid)]
    for method in args.methods.split(","):
        extra = [f"num_steps={args.num_steps}", *METHOD_EXTRAS.get(method, [])]
        rows.append(
            (
                f"ours: `method={method}`",
                measure(
                    {
                        "kind": "ours",
                        "method": method,
                        "num_envs": n,
                        "num_workers": 1,
                        "extra": extra,
                        **base,
                    }
                ),
            )
        )
    if peer is not None:
        rows.append(("peer: torch-ac PPOAlgo (+ its ParallelEnv)", peer))
    for name, row in rows:
        ours = name.startswith("ours")
        ratio_raw = f"{row['fps'] / raw['fps']:.2f}" if ours else ""
        ratio_peer = f"{row['fps'] / peer['fps']:.2f}" if ours and peer else ""
        lines.append(
            f"| {name} | {row['fps']:,.0f} | {ratio_raw} | {ratio_peer} | {row['peak_mb']:,.0f} |"
        )

    if not args.no_scaling:
        lines += [
            "",
            "Scaling (`method=sparse`, 128 steps per env per batch):",
            "",
            "| envs | workers | raw frames/s | ours frames/s | ours/raw |",
            "|---:|---:|---:|---:|---:|",
        ]
        for envs, workers in ((8, 1), (16, 1), (32, 1), (16, 2), (32, 2)):
            r = measure({"kind": "raw", "num_envs": envs, "num_workers": workers, **base})
            o = measure(
                {
                    "kind": "ours",
                    "method": "sparse",
                    "num_envs": envs,
                    "num_workers": workers,
                    "extra": ["num_steps=128"],
                    **base,
                }
            )
            lines.append(
                f"| {envs} | {workers} | {r['fps']:,.0f} | {o['fps']:,.0f} | "
                f"{o['fps'] / r['fps']:.2f} |"
            )
    table = "\n".join(lines)
    print(table)
    if args.out:
        args.out.write_text(table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
