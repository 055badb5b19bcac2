"""Raw random-action rate of the batched engine beside plain minigrid, one core each.

Rows (each in its own child process, one torch thread, interleaved over ``--repeats``):
plain minigrid (the project's gym env with minigrid's own ``gen_obs`` and room generator,
one env, resets included), the project's gym env with its numpy observation encoder, the
layout generation cost per reset (the gym env's ``reset(seed=...)``, what the engine's layout
stream runs), and the engine (``BatchedMiniGridEnv.step_tensors``: view, statistics,
auto-resets) at each N (and each ``--array-backends``: numpy or torch arrays,
``infodist.envs.batched.arrays``), its layouts generated ahead of time
(:meth:`LayoutStream.prefetch`) so the timed loop is the step alone; ``all-in`` charges the
layouts it consumed at the measured generation cost to the same core. Memory: the child's peak RSS.

    python -m scripts.bench_batched [--env multiroom_n2] [--sizes 256,1024,4096]
        [--array-backends numpy,torch] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np


def plain_rate(env_name: str, frames: int, fast_obs: bool) -> dict:
    from infodist.envs import make_env

    # plain minigrid (fast_obs False) draws its rooms with minigrid's own generator too
    env = make_env(env_name, fast_obs=fast_obs, minigrid_generator=not fast_obs)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 7, frames).tolist()
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return {"fps": frames / (time.perf_counter() - start)}


def layout_cost(env_name: str, count: int) -> dict:
    from infodist.envs.batched import LayoutStream

    stream = LayoutStream(env_name, 0, chunk=count)
    start = time.perf_counter()
    stream.prefetch(count)
    return {"ms_per_layout": (time.perf_counter() - start) / count * 1e3}


def layouts_needed(num_envs: int, steps: int) -> int:
    """Layouts a timed engine row may take: the first reset's, plus one per 12 steps per env,
    well above the random-action reset rate (episodes of 1-40 steps, ~35 on average)."""
    return num_envs + num_envs * (steps + 12) // 12


def engine_rate(
    env_name: str, num_envs: int, steps: int, device: str, pool: str, arrays: str = "auto"
) -> dict:
    import torch

    from infodist.envs import make_batched_env
    from infodist.envs.batched import Layouts

    env = make_batched_env(env_name, num_envs, seed=0, device=device, array_backend=arrays)
    stream = env.engine.layouts
    with np.load(pool) as saved:  # generated ahead of time, the stream's own first layouts
        count = layouts_needed(num_envs, steps)
        stream.preload(Layouts(*(saved[k][:count] for k in ("grid", "contents", "agent"))))
    env.reset_tensors()
    g = torch.Generator().manual_seed(0)
    actions = [torch.randint(0, 7, (num_envs,), generator=g).to(device) for _ in range(steps)]
    for a in actions[:5]:  # warm-up
        env.step_tensors(a)
    taken = stream.taken
    ready = count - stream.taken
    start = time.perf_counter()
    for a in actions[5:]:
        env.step_tensors(a)
    if device != "cpu":
        torch.cuda.synchronize()
    elapsed = time.perf_counter() - start
    resets = stream.taken - taken
    assert resets <= ready, "the timed loop generated layouts: raise the prefetch"
    frames = (steps - 5) * num_envs
    return {"fps": frames / elapsed, "resets_per_frame": resets / frames}


def peak_rss_mb() -> float:
    """This process's peak RSS (``VmHWM``; ``ru_maxrss`` would carry the parent's over exec)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_child(spec: dict) -> None:
    kind = spec["kind"]
    if kind != "envpool":  # EnvPool's python may have no torch
        import torch

        torch.set_num_threads(1)
    if kind == "envpool":
        out = envpool_rate(spec["num_envs"], spec["steps"])
    elif kind == "plain":
        out = plain_rate(spec["env"], spec["frames"], spec["fast_obs"])
    elif kind == "layouts":
        out = layout_cost(spec["env"], spec["count"])
    else:
        out = engine_rate(
            spec["env"],
            spec["num_envs"],
            spec["steps"],
            spec["device"],
            spec["pool"],
            spec.get("arrays", "auto"),
        )
    out["rss_mb"] = peak_rss_mb()
    print(json.dumps(out))


def envpool_rate(num_envs: int, steps: int) -> dict:
    """EnvPool's C++ MiniGrid-MultiRoom-N2-S4 (its own generator; no lava, key, ball or box
    variants), one thread, the same random-action loop (its resets are inside its step)."""
    import envpool

    env = envpool.make(
        "MiniGrid-MultiRoom-N2-S4-v0",
        env_type="gymnasium",
        num_envs=num_envs,
        batch_size=num_envs,
        num_threads=1,
        thread_affinity_offset=-1,
        seed=0,
    )
    env.reset()
    rng = np.random.default_rng(0)
    actions = [rng.integers(0, 7, num_envs).astype(np.int32) for _ in range(steps)]
    for a in actions[:5]:
        env.step(a)
    start = time.perf_counter()
    for a in actions[5:]:
        env.step(a)
    return {"fps": (steps - 5) * num_envs / (time.perf_counter() - start)}


def measure(spec: dict, python: str = sys.executable) -> dict:
    if spec["kind"] == "envpool":
        python = spec["python"]
    root = str(Path(__file__).resolve().parents[1])
    cmd = [
        python,
        "-c",
        f"import sys; sys.path.insert(0, {root!r}); from scripts.bench_batched import main; main()",
        "--child",
        json.dumps(spec),
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="multiroom_n2")
    parser.add_argument("--sizes", default="256,1024,4096")
    parser.add_argument("--plain-frames", type=int, default=20_000)
    parser.add_argument("--engine-frames", type=int, default=400_000, help="per N (>= 40 steps)")
    parser.add_argument("--layouts", type=int, default=500, help="timed layout generations")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--device", default="cpu")
    parser.add_argument(
        "--array-backends",
        default="auto",
        help="the engine's arrays, comma-separated (auto, numpy, torch): one row per N each",
    )
    parser.add_argument("--out", type=Path)
    parser.add_argument(
        "--envpool-python",
        help="a python with envpool installed (e.g. a venv under /tmp): adds EnvPool's row",
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        run_child(json.loads(args.child))
        return 0
    env, sizes = args.env, [int(s) for s in args.sizes.split(",")]
    specs = {
        "plain minigrid (gym env, minigrid's gen_obs)": {
            "kind": "plain",
            "env": env,
            "frames": args.plain_frames,
            "fast_obs": False,
        },
        "the project's gym env (its numpy encoder)": {
            "kind": "plain",
            "env": env,
            "frames": args.plain_frames,
            "fast_obs": True,
        },
        "layout generation": {"kind": "layouts", "env": env, "count": args.layouts},
    }
    steps_of = {n: max(45, args.engine_frames // n) for n in sizes}
    pool = Path(tempfile.mkdtemp()) / "layouts.npz"
    need = max(layouts_needed(n, steps) for n, steps in steps_of.items())
    print(f"generating {need} layouts ahead of time ...", file=sys.stderr, flush=True)
    from infodist.envs.batched import LayoutStream

    stream = LayoutStream(env, 0, chunk=need)
    ahead = stream.take(need)
    np.savez(pool, grid=ahead.grid, contents=ahead.contents, agent=ahead.agent)
    if args.envpool_python:
        specs["EnvPool MiniGrid-MultiRoom-N2-S4 N=256 (C++, 1 thread)"] = {
            "kind": "envpool",
            "python": args.envpool_python,
            "num_envs": 256,
            "steps": steps_of.get(256, 1000),
        }
    backends = args.array_backends.split(",")
    for n in sizes:
        for arrays in backends:
            label = f"engine N={n}" + ("" if backends == ["auto"] else f" ({arrays} arrays)")
            specs[label] = {
                "kind": "engine",
                "env": env,
                "num_envs": n,
                "steps": steps_of[n],
                "device": args.device,
                "pool": str(pool),
                "arrays": arrays,
            }
    runs: dict[str, list[dict]] = {name: [] for name in specs}
    for _ in range(args.repeats):
        for name, spec in specs.items():
            runs[name].append(measure(spec))
            print(name, runs[name][-1], file=sys.stderr, flush=True)

    def median(name: str, key: str) -> float:
        return statistics.median(r[key] for r in runs[name])

    def spread(name: str, key: str) -> str:
        values = [r[key] for r in runs[name]]
        return f"{min(values):,.0f}-{max(values):,.0f}"

    plain = median("plain minigrid (gym env, minigrid's gen_obs)", "fps")
    layout_ms = median("layout generation", "ms_per_layout")
    layout_lo = min(r["ms_per_layout"] for r in runs["layout generation"])
    layout_hi = max(r["ms_per_layout"] for r in runs["layout generation"])
    lines = [
        f"Machine: {os.cpu_count()} cores ({platform.processor() or platform.machine()}), "
        f"python {platform.python_version()}; date {date.today()}; device {args.device}; "
        f"command: `python -m scripts.bench_batched {' '.join(argv or sys.argv[1:])}`",
        "",
        f"Env `{env}`, uniform random actions, one torch thread per child process, "
        f"{args.repeats} interleaved runs per row (median, min-max). Layout generation: "
        f"{layout_ms:.2f} ms per reset (median; min-max {layout_lo:.2f}-{layout_hi:.2f}).",
        "",
        "| row | steps/s (median) | min-max | / plain minigrid | all-in steps/s "
        "(layouts on the same core) | all-in / plain | resets per env-step | peak RSS (MB) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in specs:
        if name == "layout generation":
            continue
        fps = median(name, "fps")
        rss = median(name, "rss_mb")
        if name.startswith("engine"):
            per_frame = median(name, "resets_per_frame")
            all_in = 1 / (1 / fps + per_frame * layout_ms / 1e3)
            extra = f"{all_in:,.0f} | {all_in / plain:.1f} | {per_frame:.4f}"
        else:
            extra = " | | "
        lines.append(
            f"| {name} | {fps:,.0f} | {spread(name, 'fps')} | {fps / plain:.1f} | {extra} "
            f"| {rss:,.0f} |"
        )
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
