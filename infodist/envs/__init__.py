"""The MultiRoom curriculum: M1 (two rooms) and the six M2 transfer targets, as gym envs.

Importing this package registers every env's gym id.
"""

from infodist.envs.registry import ENV_NAMES, GYM_IDS, UnknownEnvError, make_env

__all__ = ["ENV_NAMES", "GYM_IDS", "UnknownEnvError", "make_env"]
