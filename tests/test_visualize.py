"""Episode GIFs of a checkpoint, with the learned proximity overlaid for InfODist."""

from __future__ import annotations

from PIL import Image

from tests.conftest import fake_infodist_checkpoint, run_module


def test_gif_of_greedy_episodes_with_the_proximity_overlay(tmp_path):
    ckpt = fake_infodist_checkpoint(tmp_path / "checkpoint.pt")
    out = tmp_path / "episodes.gif"
    done = run_module(
        "infodist.visualize",
        f"checkpoint={ckpt}",
        f"out={out}",
        "episodes=2",
        "proximity=true",
        "sample=true",
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    with Image.open(out) as gif:
        assert gif.format == "GIF" and gif.n_frames >= 4
        width, height = gif.size
        assert width == 13 * 32 and height > width  # the full grid plus the caption strip


def test_visualize_rejects_bad_input_in_one_line(tmp_path):
    done = run_module("infodist.visualize", f"out={tmp_path / 'x.gif'}")
    assert done.returncode == 2 and "missing checkpoint" in done.stderr
    ckpt = fake_infodist_checkpoint(tmp_path / "checkpoint.pt")
    done = run_module("infodist.visualize", f"checkpoint={ckpt}", "out=x.gif", "sample=maybe")
    assert done.returncode == 2 and "sample must be true or false" in done.stderr
    assert "Traceback" not in done.stderr
