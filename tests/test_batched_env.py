"""The batched engine is the gym env: same layouts, and step for step the same view, full grid,
reward, terminated and truncated (minigrid's own ``gen_obs`` and ``FullyObsWrapper`` are the
reference), under random actions, the oracle's plans and hand-picked cases.

The default run checks a few hundred seeds and a few thousand transitions per task; the
``slow`` ones the issue's 10,000 seeds and >= 10,000 transitions per task.
"""

from __future__ import annotations

import os
from functools import cache

import gymnasium as gym
import numpy as np
import pytest
import torch
from minigrid.core.actions import Actions
from minigrid.core.world_object import Ball, Box, Door, Key, Lava, Wall
from minigrid.wrappers import FullyObsWrapper
from torchrl.envs.utils import check_env_specs

from infodist.envs import make_batched_env
from infodist.envs.batched import BatchedEngine, LayoutStream, layout_seed
from infodist.envs.batched.layouts import encode_layout, layout_env
from infodist.envs.layout import exit_door_front
from infodist.envs.oracle import shortest_actions
from infodist.envs.registry import SPECS, resolve
from infodist.envs.vector_env import MiniGridVecEnv
from infodist.errors import ConfigError
from tests.conftest import NEEDS_CPP

TASKS = tuple(SPECS)  # the 7 curriculum tasks and the 1-room sanity task
#: Where the engine under test runs: scripts/gpu_check.sh sets INFODIST_TEST_DEVICE=cuda.
DEVICE = os.environ.get("INFODIST_TEST_DEVICE", "cpu")
#: The engine's array backends on DEVICE (numpy holds the envs on the CPU only; the default
#: there). Every equivalence test runs each.
BACKENDS = ["numpy", "torch"] if torch.device(DEVICE).type == "cpu" else ["torch"]
DIR_OF_STEP = {(1, 0): 0, (0, 1): 1, (-1, 0): 2, (0, -1): 3}


def reference_env(name: str) -> gym.Env:
    """The gym env with minigrid's own observation code and room generator (the reference)."""
    return gym.make(resolve(name).gym_id, fast_obs=False, minigrid_generator=True)


def reference_obs(env: gym.Env) -> tuple[np.ndarray, np.ndarray]:
    """minigrid's ``gen_obs()["image"]`` and ``FullyObsWrapper``'s image of ``env`` now."""
    u = env.unwrapped
    return u.gen_obs()["image"], FullyObsWrapper(env).observation({})["image"]


# -- (a) layouts ---------------------------------------------------------------------------
def check_layouts(name: str, seed: int, count: int, num_envs: int = 100) -> None:
    stream = LayoutStream(name, seed, chunk=num_envs)
    engine = BatchedEngine(stream, num_envs)
    env = reference_env(name)
    for start in range(0, count, num_envs):
        engine.reset()
        grid = engine.inner_grid().numpy()
        x, y = (t.numpy() for t in engine.agent_xy)
        for i in range(num_envs):
            k = start + i
            env.reset(seed=layout_seed(seed, k))
            u = env.unwrapped
            where = f"{name} layout {k}"
            assert np.array_equal(grid[i], u.grid.encode()), where
            assert (x[i], y[i]) == tuple(u.agent_pos), where
            assert engine.agent_dir[i] == u.agent_dir, where
            for cell, obj in enumerate(u.grid.grid):
                if isinstance(obj, Box):
                    inside = engine.contents[i, engine.pad + cell % u.width]
                    inside = inside[engine.pad + cell // u.width].tolist()
                    assert inside == list(obj.contains.encode()), where
    assert stream.taken == count


@pytest.mark.parametrize("name", TASKS)
def test_layouts_are_the_gym_envs(name: str) -> None:
    check_layouts(name, seed=0, count=60, num_envs=30)


@pytest.mark.slow
@pytest.mark.parametrize("name", TASKS)
def test_layouts_are_the_gym_envs_10k_seeds(name: str) -> None:
    check_layouts(name, seed=7, count=10_000, num_envs=500)


def test_layouts_are_drawn_without_an_observation() -> None:
    """The layout env's reset computes no view (a fifth of a layout's cost); the layouts
    are the observing env's (``check_layouts`` compares them with minigrid's encoding)."""
    env = layout_env("multiroom_key")
    obs, _ = env.reset(seed=3)
    assert obs["image"] is None and env.unwrapped._codes is None
    observing = reference_env("multiroom_key")
    observing.reset(seed=3)
    grid, contents, agent = encode_layout(env)
    assert np.array_equal(grid, observing.unwrapped.grid.encode())
    assert agent.tolist() == [*observing.unwrapped.agent_pos, observing.unwrapped.agent_dir]


def test_layout_stream_is_deterministic_and_chunk_free() -> None:
    a = LayoutStream("multiroom_box", 3, chunk=7)
    b = LayoutStream("multiroom_box", 3, chunk=64, workers=1)
    try:
        parts = [a.take(5), a.take(9), a.take(1)]
        whole = b.take(15)
        assert np.array_equal(np.concatenate([p.grid for p in parts]), whole.grid)
        assert np.array_equal(np.concatenate([p.agent for p in parts]), whole.agent)
        assert np.array_equal(np.concatenate([p.contents for p in parts]), whole.contents)
        other = LayoutStream("multiroom_box", 4).take(15)
        assert not np.array_equal(other.grid, whole.grid)
    finally:
        b.close()


# -- (b) lockstep against the gym envs -----------------------------------------------------
class Twin:
    """``num_envs`` reference gym envs that follow the batched env's layout stream: env i
    starts on layout i, and every reset takes the next layout, the reset envs in index order."""

    def __init__(self, name: str, num_envs: int, seed: int) -> None:
        self.envs = [reference_env(name) for _ in range(num_envs)]
        self.seed, self.next_layout = seed, 0
        self.plans: list[list[int]] = [[] for _ in range(num_envs)]

    def reset(self, i: int, policy: str, rng: np.random.Generator) -> None:
        env = self.envs[i]
        env.reset(seed=layout_seed(self.seed, self.next_layout))
        self.next_layout += 1
        plan = shortest_actions(env) if policy != "random" else []
        if policy == "mixed":  # a prefix of the plan, then random actions
            plan = plan[: int(rng.integers(0, len(plan) + 1))]
        self.plans[i] = plan

    def action(self, i: int, rng: np.random.Generator) -> int:
        return self.plans[i].pop(0) if self.plans[i] else int(rng.integers(0, 7))


def assert_same_obs(out: dict[str, np.ndarray], twin: Twin, where: str) -> None:
    for i, env in enumerate(twin.envs):
        view, full = reference_obs(env)
        assert np.array_equal(out["observation"][i], view), f"{where} env {i}: view"
        assert np.array_equal(out["full_grid"][i], full), f"{where} env {i}: full grid"


def run_lockstep(
    name: str,
    num_envs: int,
    steps: int,
    policy: str,
    seed: int = 0,
    compile: bool = False,
    backend: str = "auto",
) -> dict:
    """Step the batched env and its gym twin with the same actions; compare everything."""
    rng = np.random.default_rng(seed)
    env = make_batched_env(
        name,
        num_envs,
        seed=seed,
        device=DEVICE,
        full_grid=True,
        compile_step=compile,
        array_backend=backend,
    )
    assert env.engine.compiled is compile
    assert backend == "auto" or env.engine.ops.name == backend
    twin = Twin(name, num_envs, seed)
    for i in range(num_envs):
        twin.reset(i, policy, rng)
    current = env.reset_arrays()
    assert_same_obs(current, twin, f"{name} reset")
    counts = {"transitions": 0, "episodes": 0, "successes": 0, "lava": 0, "truncated": 0}
    for t in range(steps):
        actions = np.array([twin.action(i, rng) for i in range(num_envs)])
        out = env.step_arrays(actions)
        for i, gym_env in enumerate(twin.envs):
            _, reward, terminated, truncated, _ = gym_env.step(int(actions[i]))
            where = f"{name} {policy} step {t} env {i}"
            assert out["reward"][i, 0] == np.float32(reward), where
            assert out["terminated"][i, 0] == terminated, where
            assert out["truncated"][i, 0] == truncated, where
            assert out["done"][i, 0] == (terminated or truncated), where
            assert out["success"][i, 0] == (terminated and reward > 0), where
            counts["successes"] += bool(terminated and reward > 0)
            counts["lava"] += bool(terminated and reward == 0)
            counts["truncated"] += bool(truncated)
        assert_same_obs(out, twin, f"{name} {policy} step {t}")
        counts["transitions"] += num_envs
        done = out["done"][:, 0]
        if done.any():
            for i in np.flatnonzero(done):
                twin.reset(int(i), policy, rng)
                counts["episodes"] += 1
            fresh = env.reset_arrays(done)
            for key in ("observation", "full_grid"):
                current[key] = np.where(done[:, None, None, None], fresh[key], out[key])
            assert_same_obs(current, twin, f"{name} {policy} reset after step {t}")
            assert (fresh["episode_length"][done] == 0).all()
    env.close()
    return counts


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", TASKS)
def test_random_actions_match_gym(name: str, backend: str) -> None:
    steps = 20 * SPECS[name].rooms + 5  # past the horizon: every env resets at least once
    counts = run_lockstep(name, num_envs=12, steps=steps, policy="random", backend=backend)
    assert counts["transitions"] == 12 * steps and counts["episodes"] >= 12


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", TASKS)
def test_oracle_plans_match_gym(name: str, backend: str) -> None:
    counts = run_lockstep(name, num_envs=6, steps=35, policy="oracle", backend=backend)
    assert counts["successes"] >= 6  # every first episode is solved, rewards compared


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", TASKS)
def test_oracle_prefix_then_random_match_gym(name: str, backend: str) -> None:
    run_lockstep(name, num_envs=6, steps=40, policy="mixed", seed=1, backend=backend)


@pytest.mark.slow
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("policy", ["random", "oracle", "mixed"])
@pytest.mark.parametrize("name", TASKS)
def test_10k_transitions_match_gym(name: str, policy: str, backend: str) -> None:
    counts = run_lockstep(name, num_envs=50, steps=200, policy=policy, seed=11, backend=backend)
    assert counts["transitions"] == 10_000
    print(name, policy, counts)


@NEEDS_CPP
def test_the_compiled_engine_matches_gym() -> None:
    """``compile_env=true``: the torch.compile'd transition is the gym env's, step for step
    (keys, doors, resets; one compile, ~10 s)."""
    counts = run_lockstep("multiroom_key", num_envs=8, steps=60, policy="mixed", compile=True)
    assert counts["episodes"] >= 8 and counts["successes"] >= 1


@NEEDS_CPP
def test_compiled_engines_share_one_graph_and_each_steps_its_own_state() -> None:
    """Engines in one process reuse the compiled graph (no recompile per instance); each
    still steps its own envs: two of them, interleaved, equal their eager twins."""
    pairs = [
        [
            make_batched_env("multiroom_key", 8, seed=s, full_grid=True, compile_step=c)
            for c in (False, True)
        ]
        for s in (1, 2)
    ]
    for pair in pairs:
        for env in pair:
            env.reset_tensors()
    g = torch.Generator().manual_seed(0)
    for _ in range(150):
        for eager, compiled in pairs:
            actions = torch.randint(0, 7, (8,), generator=g)
            a, b = eager.step_tensors(actions), compiled.step_tensors(actions)
            for key in a:
                assert torch.equal(a[key], b[key]), key
            eager.reset_tensors(a["done"][:, 0])
            compiled.reset_tensors(b["done"][:, 0])


@NEEDS_CPP
@pytest.mark.slow
@pytest.mark.parametrize("name", TASKS)
def test_the_compiled_engine_matches_gym_on_every_task(name: str) -> None:
    counts = run_lockstep(name, num_envs=50, steps=200, policy="mixed", seed=12, compile=True)
    assert counts["transitions"] == 10_000


# -- hand-picked cases -----------------------------------------------------------------------
@cache
def stream_of(name: str) -> LayoutStream:
    return LayoutStream(name, 0)


def load_state(engine: BatchedEngine, env: gym.Env) -> None:
    """Put the gym env's whole current state (not only a fresh layout) into engine env 0."""
    u = env.unwrapped
    carrying = u.carrying
    u.carrying = None
    grid, contents, agent = encode_layout(env)
    u.carrying = carrying
    from infodist.envs.batched.layouts import Layouts

    engine.load(torch.tensor([0]), Layouts(grid[None], contents[None], agent[None]))
    if carrying is not None:
        host = engine.ops.from_host  # the engine's own arrays (numpy or torch)
        engine.carrying[0] = host(np.array(carrying.encode(), dtype=np.uint8))
        if getattr(carrying, "contains", None) is not None:
            engine.carried_contents[0] = host(np.array(carrying.contains.encode(), np.uint8))
    engine.step_count[0] = u.step_count


def replay(env: gym.Env, actions: list[int]) -> list[tuple[float, bool, bool]]:
    """Step the gym env and a one-env engine per array backend, each loaded with its state;
    compare every step."""
    name = next(n for n, s in SPECS.items() if s.gym_id == env.spec.id)
    engines = {b: BatchedEngine(stream_of(name), 1, DEVICE, array_backend=b) for b in BACKENDS}
    view, full = reference_obs(env)
    for backend, engine in engines.items():
        load_state(engine, env)
        assert np.array_equal(engine.observe()[0].cpu().numpy(), view), f"{backend} start: view"
        start_full = engine.observe_full()[0].cpu().numpy()
        assert np.array_equal(start_full, full), f"{backend} start: full grid"
    outcomes, held = [], []
    for t, action in enumerate(actions):
        _, reward, terminated, truncated, _ = env.step(action)
        view, full = reference_obs(env)
        for backend, engine in engines.items():
            result = engine.step(torch.tensor([action]), full=True)
            where = f"{backend} step {t} ({Actions(action).name})"
            assert np.array_equal(result.observation[0].cpu().numpy(), view), f"{where}: view"
            assert np.array_equal(result.full[0].cpu().numpy(), full), f"{where}: full grid"
            assert result.reward[0].item() == np.float32(reward), f"{where}: reward"
            assert bool(result.terminated[0]) == terminated, f"{where}: terminated"
            assert bool(result.truncated[0]) == truncated, f"{where}: truncated"
        outcomes.append((reward, terminated, truncated))
        held.append(None if env.unwrapped.carrying is None else env.unwrapped.carrying.type)
        if terminated or truncated:
            break
    replay.held = held  # what the agent carried after each step (for the cases' own checks)
    return outcomes


def stand_before(env: gym.Env, cell: tuple[int, int], target: tuple[int, int]) -> None:
    """Put the agent on ``cell`` (cleared) facing the adjacent ``target``."""
    u = env.unwrapped
    u.grid.set(*cell, None)
    u.agent_pos = cell
    u.agent_dir = DIR_OF_STEP[(target[0] - cell[0], target[1] - cell[1])]


def at_exit_door(name: str, seed: int = 0) -> tuple[gym.Env, tuple[int, int], tuple[int, int]]:
    """A reset env whose agent faces the exit door of room 0; returns (env, cell, door)."""
    env = reference_env(name)
    env.reset(seed=seed)
    room = env.unwrapped.rooms[0]
    cell, door = exit_door_front(room), tuple(map(int, room.exitDoorPos))
    stand_before(env, cell, door)
    return env, cell, door


L, R, F = int(Actions.left), int(Actions.right), int(Actions.forward)
P, D, T, DONE = int(Actions.pickup), int(Actions.drop), int(Actions.toggle), int(Actions.done)


def test_locked_door_without_then_with_the_key() -> None:
    env, _, door = at_exit_door("multiroom_key")
    u = env.unwrapped
    assert u.grid.get(*door).is_locked
    replay(env, [T, T, F])  # no key: stays locked, cannot pass
    assert u.grid.get(*door).is_locked
    wrong = next(c for c in ("red", "green", "blue", "purple") if c != u.grid.get(*door).color)
    u.carrying = Key(wrong)
    replay(env, [T, F])  # the wrong key: still locked
    assert u.grid.get(*door).is_locked
    u.carrying = Key(u.grid.get(*door).color)
    replay(env, [T, F, F])  # the right key: open (state 0), walk through carrying it
    assert u.grid.get(*door).is_open and not u.grid.get(*door).is_locked


@pytest.mark.parametrize("make", [lambda: Key("yellow"), lambda: Ball("blue"), Box])
def test_pickup_and_drop(make) -> None:
    env, cell, door = at_exit_door("multiroom_n2", seed=3)
    u = env.unwrapped
    obj = make() if not isinstance(make, type) else Box("green", contains=Key("red"))
    u.agent_dir = (u.agent_dir + 2) % 4  # face into the room
    front = tuple(u.front_pos)
    if u.grid.get(*front) is not None:
        pytest.skip("front cell taken")
    u.grid.set(*front, obj)
    # pick up; pick up again with full hands (no-op); drop onto the door (no-op: not empty);
    # turn and drop onto floor; pick it up again; drop; forward into it (blocked).
    outcomes = replay(env, [P, P, R, R, D, L, L, D, P, L, D, R, D, F, P, F])
    assert all(r == 0 for r, _, _ in outcomes)
    assert replay.held[:5] == [obj.type] * 5 and None in replay.held[5:]


def test_opening_a_box() -> None:
    env, _, door = at_exit_door("multiroom_box")
    u = env.unwrapped
    u.grid.grid = [None if isinstance(o, Box) else o for o in u.grid.grid]  # the key's box
    u.agent_dir = (u.agent_dir + 2) % 4  # face into the room
    u.grid.set(*tuple(u.front_pos), Box("purple", contains=Key(u.grid.get(*door).color)))
    # carry the full box to the locked door (no key: stays locked), carry it back, drop it,
    # open it, take the key, open the door, walk through
    replay(env, [P, R, R, T, L, L, D, T, P, L, L, T, F, F])
    assert u.grid.get(*door).is_open
    env, _, _ = at_exit_door("multiroom_box", seed=1)
    u = env.unwrapped
    u.agent_dir = (u.agent_dir + 2) % 4
    u.grid.set(*tuple(u.front_pos), Box("red"))  # an empty box leaves an empty cell
    replay(env, [T, F, T])


def test_walking_into_lava_ends_with_reward_0() -> None:
    env, cell, door = at_exit_door("multiroom_lava")
    u = env.unwrapped
    u.agent_dir = (u.agent_dir + 2) % 4
    u.grid.set(*tuple(u.front_pos), Lava())
    outcomes = replay(env, [T, P, F])  # toggle and pickup do nothing to lava
    assert outcomes[-1] == (0, True, False)


def test_closing_a_door_behind_you() -> None:
    env, cell, door = at_exit_door("multiroom_n2", seed=5)
    # open, walk through and on, turn round, walk back, close it; the view is cut again
    replay(env, [T, F, F, L, L, F, T, F, T, T, F])


def test_done_and_facing_a_wall() -> None:
    env = reference_env("multiroom_n2")
    env.reset(seed=2)
    left, top = map(int, env.unwrapped.rooms[0].top)
    stand_before(env, (left + 1, top + 1), (left + 1, top))  # facing the room's top wall
    replay(env, [DONE, F, P, T, D, DONE, F])
    assert tuple(env.unwrapped.agent_pos) == (left + 1, top + 1)


def test_step_limit_and_goal_on_the_last_step() -> None:
    env = reference_env("multiroom_n1")
    env.reset(seed=0)
    max_steps = env.unwrapped.max_steps
    outcomes = replay(env, [L] * max_steps)
    assert len(outcomes) == max_steps and outcomes[-1] == (0, False, True)
    env.reset(seed=0)
    plan = shortest_actions(env)
    env.unwrapped.step_count = max_steps - len(plan)
    outcomes = replay(env, plan)
    reward, terminated, truncated = outcomes[-1]
    assert terminated and truncated and reward == pytest.approx(0.1)


def test_occluders_in_the_view() -> None:
    """Closed, locked and open doors and walls around the agent: process_vis's occlusion."""
    rng = np.random.default_rng(0)
    env = reference_env("multiroom_n2")
    for seed in range(20):
        env.reset(seed=seed)
        u = env.unwrapped
        for x in range(1, u.width - 1):
            for y in range(1, u.height - 1):
                if (x, y) != tuple(u.agent_pos) and rng.random() < 0.3:
                    u.grid.set(
                        x,
                        y,
                        rng.choice(
                            [
                                Wall(),
                                Door("red"),
                                Door("blue", is_open=True),
                                Door("green", is_locked=True),
                                Ball("red"),
                                Lava(),
                            ]
                        ),
                    )
        replay(env, [int(a) for a in rng.integers(0, 3, 12)])


# -- TorchRL --------------------------------------------------------------------------------
def test_torchrl_specs_rollout_and_reset_masks() -> None:
    env = make_batched_env("multiroom_key", 6, seed=3, full_grid=True)
    check_env_specs(env)
    runs = []
    for _ in range(2):
        env.set_seed(3)
        torch.manual_seed(0)  # rollout's random actions
        runs.append(env.rollout(90, break_when_any_done=False))
    a, b = runs
    assert a.batch_size == torch.Size([6, 90])
    assert torch.equal(a["next", "observation"], b["next", "observation"])
    done = a["next", "done"][..., 0]
    assert done.any()  # 40-step horizon: every env truncated at least twice
    t_env, t = [int(i) for i in done.nonzero()[0]]
    assert a["episode_length"][t_env, t + 1, 0] == 0  # the reset step's root is fresh
    assert a["next", "episode_length"][t_env, t, 0] > 0
    env.close()


def test_seeded_runs_are_identical_and_seeds_differ() -> None:
    actions = np.random.default_rng(0).integers(0, 7, (50, 5))

    def run(seed: int) -> list[np.ndarray]:
        env = make_batched_env("multiroom_ball", 5, seed=seed)
        obs = [env.reset_arrays()["observation"]]
        for step_actions in actions:
            out = env.step_arrays(step_actions)
            obs.append(out["observation"])
            if out["done"].any():
                env.reset_arrays(out["done"][:, 0])
        return obs

    assert all(np.array_equal(x, y) for x, y in zip(run(4), run(4), strict=True))
    assert not np.array_equal(run(4)[0], run(5)[0])


def test_array_api_matches_minigrid_vec_env() -> None:
    """Same keys, shapes and dtypes as ``MiniGridVecEnv``'s numpy API (the fast loop's)."""
    ours = make_batched_env("multiroom_n2", 4, seed=0, full_grid=True)
    theirs = MiniGridVecEnv("multiroom_n2", 4, seed=0, full_grid=True)
    actions = np.array([0, 1, 2, 3])
    for a, b in (
        (ours.reset_arrays(), theirs.reset_arrays()),
        (ours.step_arrays(actions), theirs.step_arrays(actions)),
    ):
        assert a.keys() == b.keys()
        for key in a:
            assert (a[key].shape, a[key].dtype) == (b[key].shape, b[key].dtype), key
    assert ours.observation_spec == theirs.observation_spec.to(ours.device)
    assert ours.full_done_spec == theirs.full_done_spec
    theirs.close()


def test_full_obs_gives_the_grid_as_observation() -> None:
    env = make_batched_env("multiroom_n3", 3, seed=0, full_obs=True)
    obs = env.reset()["observation"]
    assert obs.shape == (3, 13, 13, 3)
    gym_env = reference_env("multiroom_n3")
    gym_env.reset(seed=layout_seed(0, 1))
    assert np.array_equal(obs[1].numpy(), reference_obs(gym_env)[1])


def test_device_is_kept() -> None:
    env = make_batched_env("multiroom_n1", 2, seed=0, device=DEVICE)
    td = env.rollout(3)
    assert all(v.device.type == torch.device(DEVICE).type for v in td.values(True, True))
    engine = env.engine
    returned = [engine.observe(), engine.observe_full(), engine.inner_grid(), *engine.agent_xy]
    assert all(v.device.type == torch.device(DEVICE).type for v in returned)
    # the default arrays: numpy on the CPU (cheaper dispatch), torch on any other device
    assert engine.ops.name == ("numpy" if torch.device(DEVICE).type == "cpu" else "torch")


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"num_envs": 0}, r"num_envs=0: the number of envs must be an integer >= 1"),
        ({"num_envs": 2.5}, r"num_envs=2.5: "),
        ({"seed": -1}, r"seed=-1: the seed must be an integer >= 0"),
        ({"layout_workers": -2}, r"layout_workers=-2: the number of layout processes"),
        ({"device": "gpu0"}, r"device='gpu0': device must be a torch device"),
        ({"device": "cuda:99"}, r"device='cuda:99': this machine has"),
    ],
)
def test_bad_arguments_are_refused_in_one_line_naming_the_value(arguments, message) -> None:
    call = {"name": "multiroom_n1", "num_envs": 2, "seed": 0, **arguments}
    with pytest.raises(ConfigError, match=message) as error:
        make_batched_env(**call)
    assert "\n" not in str(error.value)


def test_array_backend_errors_name_the_value_and_the_choices() -> None:
    stream = stream_of("multiroom_n1")
    with pytest.raises(ValueError, match="'jax'.*expected one of"):
        BatchedEngine(stream, 1, array_backend="jax")
    with pytest.raises(ValueError, match="needs array backend 'torch'"):
        BatchedEngine(stream, 1, compile=True, array_backend="numpy")
