"""Every method x env composes; bad input gets a one-paragraph message, not a traceback."""

from __future__ import annotations

import pytest

from infodist.config import CONF_DIR, compose, validate
from infodist.envs import ENV_NAMES
from infodist.errors import ConfigError
from tests.conftest import run_module

METHODS = sorted(p.stem for p in (CONF_DIR / "method").glob("*.yaml"))
ENVS = sorted(p.stem for p in (CONF_DIR / "env").glob("*.yaml"))


def test_config_groups_cover_the_suite():
    assert "sparse" in METHODS
    assert "sparse_matched" in METHODS, "study2's matched-frames baseline composes on every env"
    assert set(ENVS) == {*ENV_NAMES, "multiroom_n1"}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("env", ENVS)
def test_every_method_env_pair_composes(method, env):
    cfg = compose([f"method={method}", f"env={env}", "run_dir=/tmp/unused"])
    validate(cfg)
    assert cfg.method.name == method
    assert cfg.env.name == env
    assert cfg.env.max_steps == 20 * cfg.env.rooms


def test_hyper_parameters_override_from_command_line():
    cfg = compose(["lr=3e-4", "num_envs=8", "seed=3", "total_frames=1000", "run_dir=/tmp/x"])
    assert (cfg.lr, cfg.num_envs, cfg.seed, cfg.total_frames) == (3e-4, 8, 3, 1000)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("total_frames=-5", "total_frames=-5"),
        ("num_envs=0", "num_envs=0"),
        ("gamma=1.5", "gamma=1.5"),
        ("lr=-1", "lr=-1"),
        ("env.backend=gym num_workers=17", "at most num_envs=16"),
        ("curriculum.source_backend=cuda", "curriculum.source_backend='cuda'"),
    ],
)
def test_range_errors_name_the_value_and_the_range(override, needle):
    cfg = compose([*override.split(), "run_dir=/tmp/x"])
    with pytest.raises(ConfigError, match="must be") as info:
        validate(cfg)
    assert needle in str(info.value)


@pytest.mark.parametrize("value", ["-5", "0", "abc", "1.5", "true"])
def test_a_bad_method_source_budget_is_a_config_error(value):
    """method.source_frames is untyped (the method node is ``Any``): validate is its check."""
    cfg = compose(["method=sparse_matched", f"method.source_frames={value}", "run_dir=/tmp/x"])
    with pytest.raises(ConfigError, match="method.source_frames=") as info:
        validate(cfg)
    assert "must be a positive integer" in str(info.value)
    validate(compose(["method=sparse_matched", "method.source_frames=null", "run_dir=/tmp/x"]))


def test_pipeline_needs_two_envs_per_worker_shard():
    cfg = compose(
        ["env.backend=gym", "num_envs=4", "num_workers=3", "pipeline=true", "run_dir=/tmp/x"]
    )
    with pytest.raises(ConfigError, match="num_workers=3") as info:
        validate(cfg)
    assert "at most num_envs=4 / 2 with pipeline=true" in str(info.value)
    validate(
        compose(
            ["env.backend=gym", "num_envs=4", "num_workers=2", "pipeline=true", "run_dir=/tmp/x"]
        )
    )


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["lr=abc"], ["abc", "lr"]),
        (["total_frames=-5"], ["total_frames=-5", "positive integer"]),
        (["method=nope"], ["nope", "sparse"]),
        (["env=nope"], ["nope", "multiroom_n2"]),
    ],
)
def test_cli_bad_input_is_a_short_message(args, needles, tmp_path):
    result = run_module("infodist.train", *args, f"hydra.run.dir={tmp_path}", timeout=120)
    assert result.returncode != 0
    for needle in needles:
        assert needle in result.stderr
    assert "Traceback" not in result.stderr
