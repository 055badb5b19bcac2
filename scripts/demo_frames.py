"""Env frames InfODist's demonstration collection spends, per teacher (sparse_matched's budget).

    python -m scripts.demo_frames CACHE/teachers/sparse-multiroom_n2-seed0-KEY [...]

``collect_demonstrations`` plays the teacher greedily on the demonstration layouts until
``demo_count`` episodes succeed; the stored dataset keeps only the successes, so the failed
attempts' frames are not in it. This replays the same layouts with the same teacher and counts
every env step of every attempt (successful and failed), which is what InfODist's source
stage costs in env frames on top of its student's and its teacher's training frames
(results/study2/PLAN.md, "sparse_matched").
"""

from __future__ import annotations

import sys
from pathlib import Path

from infodist.envs import make_env
from infodist.methods.infodist.demonstrations import (
    TeacherDemonstrator,
    demo_layout_seeds,
    play_episode,
)
from infodist.runs.files import CHECKPOINT_NAME, read_summary

#: method=infodist's demo_count (conf/method/infodist.yaml) and its source env.
DEMO_COUNT = 2000
ENV = "multiroom_n2"


def demo_frames(teacher_dir: Path, count: int = DEMO_COUNT) -> tuple[int, int, int, int]:
    """(attempts, successes' frames, failures' frames, teacher's training frames)."""
    seed = int(read_summary(teacher_dir)["seed"])
    teacher = TeacherDemonstrator(teacher_dir / CHECKPOINT_NAME, "greedy", seed=seed)
    env = make_env(ENV)
    kept, attempts, won, lost = 0, 0, 0, 0
    try:
        for layout_seed in demo_layout_seeds(seed, 10 * count):
            states, success = play_episode(env, layout_seed, teacher)
            attempts += 1
            steps = len(states) - 1  # the reset's observation is not a step
            if success:
                kept, won = kept + 1, won + steps
                if kept == count:
                    break
            else:
                lost += steps
    finally:
        env.close()
    return attempts, won, lost, int(read_summary(teacher_dir)["frames"])


def main(paths: list[str]) -> None:
    print("teacher | seed | teacher frames | attempts | success frames | failure frames | total")
    for path in map(Path, paths):
        attempts, won, lost, trained = demo_frames(path)
        seed = read_summary(path)["seed"]
        print(f"{path.name} | {seed} | {trained} | {attempts} | {won} | {lost} | {won + lost}")


if __name__ == "__main__":
    main(sys.argv[1:])
