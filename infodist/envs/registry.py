"""Names, gym ids and the one constructor of the MultiRoom curriculum (M1 first, then M2)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
from minigrid.wrappers import FullyObsWrapper, ImgObsWrapper

from infodist.envs.fast_obs import FullGridObs
from infodist.errors import ConfigError


@dataclass(frozen=True)
class EnvSpec:
    """One curriculum env: its config name, gym id, class and constructor arguments."""

    name: str
    gym_id: str
    entry_point: str
    rooms: int
    description: str
    kwargs: dict[str, Any] = field(default_factory=dict)


_SPECS = (
    EnvSpec(
        "multiroom_n2",
        "InfODist-MultiRoom-N2-v0",
        "multiroom:MultiRoomTask",
        2,
        "M1: ITER's MultiRoom-N2, two rooms on a 13x13 grid",
    ),
    EnvSpec(
        "multiroom_n3",
        "InfODist-MultiRoom-N3-v0",
        "multiroom:MultiRoomTask",
        3,
        "M2: three rooms on the same 13x13 grid",
    ),
    EnvSpec(
        "multiroom_n3_lava",
        "InfODist-MultiRoom-N3-Lava-v0",
        "variants:LavaMultiRoom",
        3,
        "M2: three rooms with lava tiles off a shortest path",
        {"lava_off_path": True},
    ),
    EnvSpec(
        "multiroom_lava",
        "InfODist-MultiRoom-Lava-v0",
        "variants:LavaMultiRoom",
        2,
        "M2: two rooms with lava tiles; touching lava ends the episode",
    ),
    EnvSpec(
        "multiroom_key",
        "InfODist-MultiRoom-Key-v0",
        "variants:KeyMultiRoom",
        2,
        "M2: two rooms, the door is locked and its key lies in the first room",
    ),
    EnvSpec(
        "multiroom_ball",
        "InfODist-MultiRoom-Ball-v0",
        "variants:BallMultiRoom",
        2,
        "M2: two rooms, a ball blocks the doorway of the first room",
    ),
    EnvSpec(
        "multiroom_box",
        "InfODist-MultiRoom-Box-v0",
        "variants:BoxMultiRoom",
        2,
        "M2: two rooms, the door is locked and its key is hidden in a box in the first room",
    ),
)

#: Not part of the curriculum: a one-room task small enough for PPO smoke tests.
_SANITY_SPECS = (
    EnvSpec(
        "multiroom_n1",
        "InfODist-MultiRoom-N1-v0",
        "multiroom:MultiRoomTask",
        1,
        "sanity check: one room on the 13x13 grid, horizon 20",
    ),
)

ENV_NAMES: tuple[str, ...] = tuple(spec.name for spec in _SPECS)
SPECS: dict[str, EnvSpec] = {spec.name: spec for spec in (*_SPECS, *_SANITY_SPECS)}
GYM_IDS: dict[str, str] = {spec.name: spec.gym_id for spec in SPECS.values()}
_NAME_OF_ID = {spec.gym_id: spec.name for spec in SPECS.values()}


class UnknownEnvError(ConfigError):
    """An env name that is neither a config name nor a registered gym id of this suite."""


def _register() -> None:
    for spec in SPECS.values():
        if spec.gym_id not in gym.registry:
            gym.register(
                id=spec.gym_id,
                entry_point=f"infodist.envs.{spec.entry_point}",
                kwargs={"rooms": spec.rooms, **spec.kwargs},
            )


def resolve(name: str) -> EnvSpec:
    """The spec for a config name or gym id; raises :class:`UnknownEnvError` listing both."""
    if name in SPECS:
        return SPECS[name]
    if name in _NAME_OF_ID:
        return SPECS[_NAME_OF_ID[name]]
    raise UnknownEnvError(
        f"unknown env {name!r}; valid names: {', '.join(SPECS)} "
        f"(or their gym ids: {', '.join(GYM_IDS.values())})"
    )


def make_env(
    name: str,
    full_obs: bool = False,
    render_mode: str | None = None,
    fast_obs: bool = True,
    minigrid_generator: bool = False,
) -> gym.Env:
    """One env whose observations are uint8 images: the 7x7x3 egocentric view (carried object in
    the agent's cell), or with ``full_obs`` the whole 13x13x3 grid (agent cell ``[10, 0, dir]``).

    ``fast_obs=False`` computes them with minigrid's own ``gen_obs`` and ``FullyObsWrapper``
    instead of our byte-identical numpy encoder, and ``minigrid_generator=True`` draws the
    rooms with minigrid's own generator instead of ``room_chain`` (the same layouts).
    """
    env = gym.make(
        resolve(name).gym_id,
        render_mode=render_mode,
        fast_obs=fast_obs,
        minigrid_generator=minigrid_generator,
    )
    if full_obs and fast_obs:
        return FullGridObs(env)
    if full_obs:
        env = FullyObsWrapper(env)
    return ImgObsWrapper(env)


_register()
