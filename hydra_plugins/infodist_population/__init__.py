"""Hydra loads launchers only from classes defined under the ``hydra_plugins`` namespace:
this names infodist's population launcher (``infodist/launcher.py``) there."""

from infodist.launcher import PopulationLauncher as _PopulationLauncher


class PopulationLauncher(_PopulationLauncher):
    """``hydra/launcher=population`` (``conf/hydra/launcher/population.yaml``)."""


__all__ = ["PopulationLauncher"]
