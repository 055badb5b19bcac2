"""The ``key=value`` command lines of the small commands (evaluate, reward_quality, maps, GIFs).

Bad input is one paragraph naming the bad value and what is allowed, exit status 2, never a
traceback: :func:`run_command` turns every :class:`InfodistError` into that.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

from infodist.errors import InfodistError

#: How a missing required argument is shown in its error message.
PLACEHOLDERS = {"checkpoint": "PATH"}


def parse_key_values(
    argv: Sequence[str], allowed: Sequence[str], usage: str, required: Sequence[str]
) -> dict[str, str]:
    """``["a=1", "b=x"]`` -> ``{"a": "1", "b": "x"}``; unknown keys and missing required ones
    raise :class:`InfodistError` with ``usage``."""
    args: dict[str, str] = {}
    for item in argv:
        key, sep, value = item.partition("=")
        if not sep or key not in allowed:
            raise InfodistError(
                f"unknown argument {item!r}; allowed: {', '.join(allowed)}\n{usage}"
            )
        args[key] = value
    for key in required:
        if key not in args:
            raise InfodistError(f"missing {key}={PLACEHOLDERS.get(key, '...')}\n{usage}")
    return args


def int_arg(args: dict[str, str], key: str, default: int, minimum: int) -> int:
    raw = args.get(key, str(default))
    try:
        value = int(raw)
    except ValueError:
        value = minimum - 1
    if value < minimum:
        raise InfodistError(f"invalid value {key}={raw!r}: {key} must be an integer >= {minimum}")
    return value


def bool_arg(args: dict[str, str], key: str, default: bool = False) -> bool:
    raw = args.get(key, str(default)).lower()
    if raw not in ("true", "false"):
        raise InfodistError(f"invalid value {key}={args[key]!r}: {key} must be true or false")
    return raw == "true"


def run_command(
    argv: Sequence[str] | None,
    allowed: Sequence[str],
    usage: str,
    required: Sequence[str],
    body: Callable[[dict[str, str]], str],
) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run ``body``, print what it returns; 0, or 2
    with ``error: ...`` on stderr for a mistake the user can fix."""
    try:
        args = parse_key_values(sys.argv[1:] if argv is None else argv, allowed, usage, required)
        output = body(args)
    except InfodistError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(output)
    return 0
