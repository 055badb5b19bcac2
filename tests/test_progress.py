"""Progress output: a bar on terminals, plain lines (no carriage returns) in files."""

from __future__ import annotations

import io

import pytest

from infodist.config import progress_mode
from infodist.errors import ConfigError
from infodist.loop.progress import LineProgress, make_progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_auto_is_lines_in_a_file_and_a_bar_on_a_terminal():
    assert isinstance(make_progress("auto", 100, 0, "run", io.StringIO()), LineProgress)
    bar = make_progress("auto", 100, 0, "run", _Terminal())
    assert type(bar).__name__ == "tqdm"
    bar.close()
    assert make_progress("off", 100, 0, "run", io.StringIO()) is None
    assert make_progress(False, 100, 0, "run", io.StringIO()) is None  # old progress=false


def test_lines_mode_writes_readable_lines_without_carriage_returns():
    stream = io.StringIO()
    progress = make_progress("lines", 4096, 0, "sparse/multiroom_n2/seed0", stream)
    progress.every_s = 0.0
    for _ in range(2):
        progress.set_postfix({"fps": "4000", "success": "0.50"})
        progress.update(2048)
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert lines == [
        "sparse/multiroom_n2/seed0: 2048/4096 frames (50%) fps=4000 success=0.50",
        "sparse/multiroom_n2/seed0: 4096/4096 frames (100%) fps=4000 success=0.50",
    ]


def test_lines_are_throttled_but_the_last_one_always_comes():
    stream = io.StringIO()
    progress = make_progress("lines", 10, 0, "run", stream)
    progress.every_s = 3600.0
    for _ in range(10):
        progress.update(1)
    assert stream.getvalue().splitlines() == ["run: 10/10 frames (100%) "]


def test_bad_progress_value_names_the_allowed_ones():
    assert progress_mode(True) == "auto" and progress_mode("LINES") == "lines"
    with pytest.raises(ConfigError, match="progress=.*auto, bar, lines, off"):
        progress_mode("verbose")


def test_a_run_whose_stderr_is_a_file_logs_lines(tmp_path):
    from tests.conftest import TINY, run_module

    overrides = [o for o in TINY if not o.startswith("progress=")]
    done = run_module("infodist.train", *overrides, f"run_dir={tmp_path}", "progress=auto")
    assert done.returncode == 0, done.stderr
    assert "\r" not in done.stderr
    assert "sparse/multiroom_n2/seed0: 256/256 frames (100%)" in done.stderr
