"""``make bench``: env-rate ceiling vs our training loop vs torch-ac's PPO, in one run.

Every measurement runs in its own subprocess (so peak memory is its own) on the same env,
the same envs x steps per batch, epochs and minibatch size. Rates exclude start-up: the
first ``--warmup`` frames are not timed, except in the whole-sweep row, which times the
sweep command from start to end (``--sweep-frames`` per run). Prints a markdown table (and
writes it with ``--out``). Timing targets live here, never in the test suite.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import threading
import time
from datetime import date
from pathlib import Path
from typing import Any

from infodist.runs.files import read_metrics_rows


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
    env: str,
    num_envs: int,
    num_workers: int,
    frames: int,
    warmup: int,
    fast_obs: bool = True,
    pipeline: bool = False,
) -> float:
    """Random actions through the same gymnasium vector env the trainer steps: the ceiling."""
    from functools import partial

    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from infodist.envs import make_env
    from infodist.envs.vector_env import make_gym_vector_env, random_action_rate

    if fast_obs:
        vec = make_gym_vector_env(env, num_envs, num_workers, pipeline=pipeline)
    else:
        # plain minigrid: its own observation code and its own room generator
        fns = [partial(make_env, env, fast_obs=False, minigrid_generator=True)] * num_envs
        vec = SyncVectorEnv(fns, copy=False, autoreset_mode=AutoresetMode.DISABLED)
    return random_action_rate(vec, frames, warmup, pipelined=pipeline)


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
    from infodist.loop.trainer import Trainer
    from infodist.stages.cache import prepare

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
        trainer = Trainer(prepare(cfg))
        trainer.train()
        rows = read_metrics_rows(run_dir)
    first = next(r for r in rows if int(r["frames"]) >= warmup)
    last = rows[-1]
    return (int(last["frames"]) - int(first["frames"])) / (
        float(last["time/wall"]) - float(first["time/wall"])
    )


def measure_peer(env: str, num_envs: int, num_steps: int, frames: int, warmup: int) -> float:
    """torch-ac's PPOAlgo (rl-starter-files' algorithm) with its own ParallelEnv."""
    import torch
    import torch_ac

    from infodist.envs import make_env
    from scripts.bench_peer import TorchAcModel, preprocess_images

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


def measure_population(
    env: str, num_envs: int, size: int, frames: int, warmup: int, extra: list[str]
) -> float:
    """``size`` default runs (seeds 0..size-1) as one stacked population (what
    ``hydra/launcher=population`` runs per worker): the frames/s of all of them together."""
    import tempfile

    from infodist.config import compose
    from infodist.loop.population import PopulationTrainer

    with tempfile.TemporaryDirectory() as root:
        cfgs = [
            compose(
                [
                    f"env={env}",
                    f"num_envs={num_envs}",
                    f"seed={seed}",
                    f"total_frames={frames + warmup}",
                    "eval.every_frames=0",
                    "eval.episodes=1",
                    "progress=false",
                    "raw_fps_frames=0",
                    f"run_dir={root}/seed{seed}",
                    f"cache_dir={root}/cache",
                    *extra,
                ]
            )
            for seed in range(size)
        ]
        PopulationTrainer(cfgs).train()
        rows = read_metrics_rows(Path(root) / "seed0")
    first = next(r for r in rows if int(r["frames"]) >= warmup)
    last = rows[-1]
    per_run = (int(last["frames"]) - int(first["frames"])) / (
        float(last["time/wall"]) - float(first["time/wall"])
    )
    return size * per_run


def measure_whole_sweep(env: str, seeds: int, frames_per_run: int) -> float:
    """The whole sweep as a user types it: ``seeds`` default runs on ``env`` through
    ``hydra/launcher=population`` (planning, the workers' imports, each population's
    raw-rate reading, training, the final evaluations): every run's trained frames over the
    command's wall clock."""
    import tempfile

    with tempfile.TemporaryDirectory() as root:
        command = [
            sys.executable,
            "-m",
            "infodist.train",
            "-m",
            "hydra/launcher=population",
            "method=sparse",
            f"env={env}",
            "seed=" + ",".join(str(seed) for seed in range(seeds)),
            f"total_frames={frames_per_run}",
            "progress=false",  # a log, not a bar; every other setting is the default's
            f"cache_dir={root}/cache",
            f"hydra.sweep.dir={root}/sweep",
        ]
        start = time.perf_counter()
        proc = subprocess.run(command, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(f"the sweep failed:\n{proc.stderr[-3000:]}")
        summaries = [json.loads(p.read_text()) for p in Path(root).rglob("summary.json")]
    if len(summaries) != seeds:
        raise RuntimeError(f"the sweep wrote {len(summaries)} summaries, expected {seeds}")
    return sum(s["frames"] for s in summaries) / wall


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
    elif kind == "population":
        rate = measure_population(**spec)
    elif kind == "whole_sweep":
        rate = measure_whole_sweep(**spec)
    else:
        raise SystemExit(f"unknown measurement kind {kind!r}")
    print(json.dumps({"fps": rate, "peak_mb": memory.stop()}))


def measure(spec: dict[str, Any], threads: int | None = None) -> dict[str, float]:
    env = dict(os.environ, RL_WARNINGS="False", WANDB_MODE="disabled")
    proc = subprocess.run(
        [sys.executable, "-m", "scripts.bench", "--child", json.dumps(spec)],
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
METHOD_EXTRAS = {
    name: ["method.demonstrator=oracle", "method.quality_layouts=0"]
    for name in ("infodist", "infodist_full", "infodist_control")
}


def measure_concurrent(spec: dict[str, Any], copies: int) -> dict[str, float]:
    """``copies`` identical measurements started together, one per core (how a local sweep
    runs its jobs): the sum of their rates and of their peak memories."""
    env = dict(os.environ, RL_WARNINGS="False", WANDB_MODE="disabled")
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "scripts.bench", "--child", json.dumps(spec)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for _ in range(copies)
    ]
    results = []
    for proc in procs:
        out, err = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"measurement {spec} failed:\n{err[-3000:]}")
        results.append(json.loads(out.strip().splitlines()[-1]))
    return {key: sum(r[key] for r in results) for key in ("fps", "peak_mb")}


def measure_all(specs: dict[str, dict[str, Any]], repeats: int) -> dict[str, dict[str, Any]]:
    """Every spec ``repeats`` times, round-robin (so slow spells of a shared machine spread
    over all rows); per row the median rate, its min and max, and the peak memory."""
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in specs}
    for _ in range(repeats):
        for name, spec in specs.items():
            spec = dict(spec)
            copies = spec.pop("copies", 1)
            runs[name].append(measure(spec) if copies == 1 else measure_concurrent(spec, copies))
    out = {}
    for name, results in runs.items():
        rates = sorted(r["fps"] for r in results)
        out[name] = {
            "fps": statistics.median(rates),
            "min": rates[0],
            "max": rates[-1],
            "peak_mb": max(r["peak_mb"] for r in results),
        }
    return out


def spread(row: dict[str, Any]) -> str:
    return f"{row['min']:,.0f}-{row['max']:,.0f}"


#: Scaling rows: (envs, worker processes, pipelined collection).
SCALING = (
    (8, 1, False),
    (16, 1, False),
    (32, 1, False),
    (16, 2, False),
    (16, 1, True),
    (32, 1, True),
    (32, 2, True),
)


SWEEP_RAW = "sweep: plain-minigrid random actions (minigrid's gen_obs), 1 process per core"
SWEEP_RAW_FAST = "sweep: random actions, our observation encoder, 1 process per core"
SWEEP_SOLO = "sweep: `method=sparse` jobs, 1 per core (hydra/launcher=local)"
SWEEP_POPULATION = "sweep: stacked populations of gym envs (`env.backend=gym`), 1 per core"
DEFAULT_ROW = "ours: `method=sparse` (the default: batched engine)"
GYM_ROW = "ours: `method=sparse env.backend=gym`"
IN_PROCESS_ROW = "ours: `method=sparse layout_workers=0`"
ASYNC_ROW = "ours: `method=sparse env.backend=gym async_collection=true`"
SWEEP_BATCHED = "sweep: stacked populations on the batched engine (default), 1 per core"
COMPILED_ROW = "ours: `method=sparse compile_env=true` (the compile in the warm-up)"
SWEEP_COMPILED = "sweep: stacked populations on the compiled batched engine, 1 per core"
SWEEP_WHOLE = "sweep: a whole 8-seed sweep (`hydra/launcher=population`), wall clock"


def default_layout_workers(total_frames: int = 200_000) -> int:
    """What ``layout_workers=auto`` gives a default run of ``total_frames`` on this machine
    (a bench row is too short to trigger it itself)."""
    from infodist.config import compose
    from infodist.loop.build import layout_workers

    return layout_workers(compose([f"total_frames={total_frames}"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="multiroom_n2")
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--num-steps", type=int, default=128)
    parser.add_argument("--frames", type=int, default=61_440, help="timed frames per row")
    parser.add_argument("--warmup", type=int, default=8_192, help="untimed frames first")
    parser.add_argument("--repeats", type=int, default=3, help="runs per row (median kept)")
    parser.add_argument("--methods", default="sparse,infodist")
    parser.add_argument("--no-peer", action="store_true", help="skip torch-ac")
    parser.add_argument("--no-scaling", action="store_true", help="skip the scaling table")
    parser.add_argument("--no-sweep", action="store_true", help="skip the all-cores sweep rows")
    parser.add_argument(
        "--no-async", action="store_true", help="skip the async_collection=true row"
    )
    parser.add_argument("--no-compiled", action="store_true", help="skip the compile_env=true rows")
    parser.add_argument("--population", type=int, default=8, help="runs per stacked population")
    parser.add_argument(
        "--sweep-frames",
        type=int,
        default=102_400,
        help="frames per run of the whole-sweep row (0 skips it)",
    )
    parser.add_argument("--cores", type=int, default=os.cpu_count() or 1, help="sweep jobs")
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    parser.add_argument(
        "--only",
        default="",
        help="comma-separated substrings: run only the rows whose name contains one of them",
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        run_child(json.loads(args.child))
        return 0

    base = {"env": args.env, "frames": args.frames, "warmup": args.warmup}
    n = args.num_envs

    workers_default = default_layout_workers()

    def ours(
        method: str, envs: int, workers: int = 1, pipeline: bool = False, gym: bool = False
    ) -> dict[str, Any]:
        extra = [f"num_steps={args.num_steps}", *METHOD_EXTRAS.get(method, [])]
        if gym or workers > 1 or pipeline:
            extra.append("env.backend=gym")  # env worker processes are the gym backend's
        if pipeline:
            extra.append("pipeline=true")
        return {
            "kind": "ours",
            "method": method,
            "num_envs": envs,
            "num_workers": workers,
            "extra": extra,
            **base,
        }

    def raw(envs: int, workers: int = 1, pipeline: bool = False) -> dict[str, Any]:
        return {"kind": "raw", "num_envs": envs, "num_workers": workers, "pipeline": pipeline}

    specs: dict[str, dict[str, Any]] = {
        "raw: random actions, 1 process": {**raw(n), **base},
        "raw, minigrid's own gen_obs": {**raw(n), "fast_obs": False, **base},
    }

    def with_extra(spec: dict[str, Any], *extra: str) -> dict[str, Any]:
        return {**spec, "extra": [*spec["extra"], *extra]}

    for method in args.methods.split(","):
        # as a default-length run resolves layout_workers=auto on this machine
        spec = with_extra(ours(method, n), f"layout_workers={workers_default}")
        specs[DEFAULT_ROW if method == "sparse" else f"ours: `method={method}`"] = spec
    if "sparse" in args.methods.split(","):
        if workers_default:
            specs[IN_PROCESS_ROW] = with_extra(ours("sparse", n), "layout_workers=0")
        specs[GYM_ROW] = ours("sparse", n, gym=True)
        if not args.no_compiled:
            compiled = with_extra(ours("sparse", n), f"layout_workers={workers_default}")
            specs[COMPILED_ROW] = with_extra(compiled, "compile_env=true")
    if not args.no_async:
        specs[ASYNC_ROW] = with_extra(ours("sparse", n, gym=True), "async_collection=true")
    if not args.no_peer:
        specs["peer: torch-ac PPOAlgo (+ its ParallelEnv)"] = {
            "kind": "peer",
            "num_envs": n,
            "num_steps": args.num_steps,
            **base,
        }
    if not args.no_scaling:
        for envs, workers, pipeline in SCALING:
            key = f"{envs}/{workers}/{pipeline}"
            specs[f"scaling raw {key}"] = {**raw(envs, workers, pipeline), **base}
            specs[f"scaling ours {key}"] = ours("sparse", envs, workers, pipeline, gym=True)
    cores = args.cores
    if not args.no_sweep:
        specs[SWEEP_RAW] = {**raw(n), "fast_obs": False, **base, "copies": cores}
        specs[SWEEP_RAW_FAST] = {**raw(n), **base, "copies": cores}
        specs[SWEEP_SOLO] = {**ours("sparse", n), "copies": cores}
        specs[SWEEP_POPULATION] = {
            "kind": "population",
            "env": args.env,
            "num_envs": n,
            "size": args.population,
            "extra": [f"num_steps={args.num_steps}", "env.backend=gym"],
            **base,
            "copies": cores,
        }
        specs[SWEEP_BATCHED] = {
            **specs[SWEEP_POPULATION],
            "extra": [f"num_steps={args.num_steps}", "env.backend=batched"],
        }
        if not args.no_compiled:
            specs[SWEEP_COMPILED] = {
                **specs[SWEEP_BATCHED],
                "extra": [*specs[SWEEP_BATCHED]["extra"], "compile_env=true"],
            }
        if args.sweep_frames:
            specs[SWEEP_WHOLE] = {
                "kind": "whole_sweep",
                "env": args.env,
                "seeds": 8,
                "frames_per_run": args.sweep_frames,
            }
    if args.only:
        wanted = [part for part in args.only.split(",") if part]
        matched = [name for name in specs if any(w in name for w in wanted)]
        if not matched:
            parser.error(f"--only {args.only!r} matches no row")
        # every table's ratios need its reference row
        references = {"raw: random actions, 1 process"}
        if any(name.startswith("sweep") for name in matched):
            references.add(SWEEP_RAW)
        keep = references | set(matched)
        specs = {name: spec for name, spec in specs.items() if name in keep}
    results = measure_all(specs, args.repeats)

    command = " ".join(argv if argv is not None else sys.argv[1:])
    lines = [
        f"Machine: {os.cpu_count()} cores ({platform.processor() or platform.machine()}), "
        f"python {platform.python_version()}; date {date.today()}; command: "
        f"`python -m scripts.bench {command}`",
        "",
        f"Env `{args.env}`, {n} envs x {args.num_steps} steps per batch, 4 epochs, minibatch 256;"
        f" {args.frames} timed frames after {args.warmup} warm-up frames. Each row ran"
        f" {args.repeats} times, interleaved with the others: median, and min-max over runs.",
        "",
        "| row | frames/s (median) | min-max | ours/raw | ours/peer | peak memory (MB, RSS) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    raw_row = results["raw: random actions, 1 process"]
    peer_row = results.get("peer: torch-ac PPOAlgo (+ its ParallelEnv)")
    for name, row in results.items():
        if name.startswith(("scaling", "sweep")):
            continue
        is_ours = name.startswith("ours")
        ratio_raw = f"{row['fps'] / raw_row['fps']:.2f}" if is_ours else ""
        ratio_peer = f"{row['fps'] / peer_row['fps']:.2f}" if is_ours and peer_row else ""
        lines.append(
            f"| {name} | {row['fps']:,.0f} | {spread(row)} | {ratio_raw} | {ratio_peer} "
            f"| {row['peak_mb']:,.0f} |"
        )
    if DEFAULT_ROW in results and "ours: `method=infodist`" in results:
        share = results["ours: `method=infodist`"]["fps"] / results[DEFAULT_ROW]["fps"]
        lines += ["", f"`method=infodist` runs at {share:.2f} of `method=sparse`."]
    lines += [
        "",
        f"The default rows ran with `layout_workers={workers_default}` (what `auto` gives"
        " a 200k-frame run on this machine).",
    ]
    if GYM_ROW in results and DEFAULT_ROW in results:
        gain = results[DEFAULT_ROW]["fps"] / results[GYM_ROW]["fps"]
        lines += ["", f"The default batched engine runs at {gain:.2f}x the gym backend's loop."]
    if COMPILED_ROW in results and DEFAULT_ROW in results:
        gain = results[COMPILED_ROW]["fps"] / results[DEFAULT_ROW]["fps"]
        lines += ["", f"`compile_env=true` (opt-in): {gain:.2f}x the default's frames/s."]
    if IN_PROCESS_ROW in results and DEFAULT_ROW in results:
        gain = results[DEFAULT_ROW]["fps"] / results[IN_PROCESS_ROW]["fps"]
        lines += ["", f"Layouts from a worker: {gain:.2f}x generating them in the loop's process."]
    if ASYNC_ROW in results and GYM_ROW in results:
        lag = results[ASYNC_ROW]["fps"] / results[GYM_ROW]["fps"]
        lines += [
            "",
            f"`async_collection=true` (opt-in, gym backend: collects with the policy one update"
            f" old, a second process) runs at {lag:.2f}x the synchronous gym loop.",
        ]

    if not args.no_sweep:
        plain = results[SWEEP_RAW]["fps"]
        lines += [
            "",
            f"Sweep aggregate on {cores} cores ({cores} processes started together, frames/s"
            f" summed; population: {args.population} default runs stacked per process):",
            "",
            "| row | frames/s (median) | min-max | / plain-minigrid raw | peak memory (MB, RSS) |",
            "|---|---:|---:|---:|---:|",
        ]
        sweep_rows = (
            SWEEP_RAW,
            SWEEP_RAW_FAST,
            SWEEP_SOLO,
            SWEEP_POPULATION,
            SWEEP_BATCHED,
            SWEEP_COMPILED,
            SWEEP_WHOLE,
        )
        for name in sweep_rows:
            if name not in results:
                continue
            row = results[name]
            lines.append(
                f"| {name} | {row['fps']:,.0f} | {spread(row)} | {row['fps'] / plain:.2f} "
                f"| {row['peak_mb']:,.0f} |"
            )
        if SWEEP_WHOLE in results:
            lines += [
                "",
                f"The whole sweep ({args.sweep_frames:,} frames per run) counts everything a user"
                " waits for: planning, the workers' imports, each population's raw-rate reading"
                " (`raw_fps_frames`), training and the final evaluations"
                f"; it ran at {results[SWEEP_WHOLE]['fps'] / plain:.2f}x plain minigrid's"
                " random-action rate on the same cores (issue 27's target: 2.0x).",
            ]

    if not args.no_scaling and any(name.startswith("scaling") for name in results):
        lines += [
            "",
            f"Scaling (`method=sparse env.backend=gym`, {args.num_steps} steps per env per batch;"
            " raw is the same vector env with random actions, stepped shard by shard when"
            " pipelined):",
            "",
            "| envs | workers | pipeline | raw frames/s | ours frames/s | ours min-max "
            "| ours/raw |",
            "|---:|---:|---|---:|---:|---:|---:|",
        ]
        for envs, workers, pipeline in SCALING:
            key = f"{envs}/{workers}/{pipeline}"
            if f"scaling ours {key}" not in results:
                continue
            r, o = results[f"scaling raw {key}"], results[f"scaling ours {key}"]
            lines.append(
                f"| {envs} | {workers} | {'yes' if pipeline else 'no'} | {r['fps']:,.0f} | "
                f"{o['fps']:,.0f} | {spread(o)} | {o['fps'] / r['fps']:.2f} |"
            )
    table = "\n".join(lines)
    print(table)
    if args.out:
        args.out.write_text(table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
