"""Whether a device a user names exists here: shared by the config check and the envs (a
leaf module: it imports torch only for a device other than ``cpu``)."""

from __future__ import annotations

from infodist.errors import ConfigError


def check_device(value: str) -> None:
    """``value`` names a torch device this machine has, or a one-line ``ConfigError``."""
    if value == "cpu":  # always there: the default's check imports no torch
        return
    import torch

    try:
        device = torch.device(value)
    except (RuntimeError, TypeError):
        raise ConfigError(
            f"invalid value device={value!r}: device must be a torch device such as cpu, "
            "cuda, cuda:1 or mps"
        ) from None
    available = {
        "cpu": True,
        "cuda": torch.cuda.is_available(),
        "mps": torch.backends.mps.is_available(),
    }.get(device.type, True)
    if not available:
        probe = "torch.cuda" if device.type == "cuda" else "torch.backends.mps"
        raise ConfigError(
            f"invalid value device={value!r}: this machine has no {device.type} device "
            f"({probe}.is_available() is False); use device=cpu"
        )
    if device.type == "cuda" and device.index is not None:
        count = torch.cuda.device_count()
        if device.index >= count:
            raise ConfigError(
                f"invalid value device={value!r}: this machine has {count} cuda device(s), "
                f"cuda:0 to cuda:{count - 1}"
            )
