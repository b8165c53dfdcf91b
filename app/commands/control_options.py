"""Control-configuration loading shared by ``sglafollow replay`` and ``sglafollow tune`` (not a subcommand)."""
from __future__ import annotations

import dataclasses
from typing import Optional

from common.errors import UserError
from control.config import ControlConfig


def load_control_config(path: Optional[str]) -> Optional[ControlConfig]:
    """The configuration file at ``path`` (None: None); an invalid file is a :class:`UserError` naming it."""
    from control.config_io import load_config

    return None if path is None else load_config(path)


def simulation_base_config(path: Optional[str]) -> ControlConfig:
    """The configuration a simulated flight starts from: the file at ``path``, else the defaults with the
    distance estimated from the ground plane (the simulation knows the gimbal angle and the height)."""
    base = load_control_config(path)
    if base is not None:
        return base
    base = ControlConfig()
    return dataclasses.replace(base, follow=dataclasses.replace(base.follow, distance_source="ground_plane"))
