"""Building the autopilot link's configuration from the control configuration, so the link's own
defence-in-depth clamps are the same limits the controllers use (never looser, never silently tighter)."""
from __future__ import annotations

import math
from typing import Any

from app.mavlink.config import LinkConfig, SetpointLimits
from control.config import ControlConfig


def setpoint_limits_for(control: ControlConfig) -> SetpointLimits:
    """The link's setpoint clamp from ``control.limits`` (m/s, rad/s)."""
    lim = control.limits
    return SetpointLimits(max_horizontal_speed_m_s=lim.max_horizontal_speed_m_s,
                          max_up_speed_m_s=lim.max_vertical_speed_m_s,
                          max_down_speed_m_s=lim.max_vertical_speed_m_s,
                          max_yaw_rate_rad_s=math.radians(lim.max_yaw_rate_deg_s))


def link_config_for(url: str, control: ControlConfig, **overrides: Any) -> LinkConfig:
    """A :class:`LinkConfig` for ``url`` whose setpoint limits come from ``control``."""
    return LinkConfig(url=url, limits=setpoint_limits_for(control), **overrides)
