"""Parameters of the mocked autopilot: the few each personality simulates (ArduPilot GUID_TIMEOUT, SYSID_*,
FS_GCS_ENABLE, WPNAV_SPEED_UP; PX4 COM_OF_LOSS_T, COM_OBL_RC_ACT, MIS_TAKEOFF_ALT, MAV_SYS_ID, MPC_TKO_SPEED),
PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET, and the personality's wire encoding (ArduPilot C cast, PX4
bytewise). Values in the autopilot's own units (s, cm/s for WPNAV_SPEED_UP, m/s, m).
"""
from __future__ import annotations

from typing import Any

from app.mavlink.dialect import mav
from app.mavlink.modes import AutopilotKind
from sim_replay.mock_autopilot.personality import decode_param, encode_param
from sim_replay.mock_autopilot.transport import MockLink
from sim_replay.mock_autopilot.validation import param_in_range


class ParameterTable:
    """The mock's parameter table (``_params``: name -> (value, is_int)) and its PARAM_* handlers.

    Mixed into :class:`sim_replay.mock_autopilot.vehicle.MockAutopilot`: the methods read and change the
    vehicle's state (``cfg``, ``p``, ``clock``, ``model``, ``mode``, ``armed``, ...) set by its constructor.
    """

    def _initial_params(self) -> dict[str, tuple[float, bool]]:
        if self.p.kind is AutopilotKind.ARDUPILOT:
            return {"GUID_TIMEOUT": (self.cfg.guid_timeout_s, False), "SYSID_THISMAV": (self.cfg.system_id, True),
                    "SYSID_MYGCS": (255.0, True), "FS_GCS_ENABLE": (0.0, True),
                    "WPNAV_SPEED_UP": (self.cfg.dynamics.takeoff_speed_m_s * 100.0, False)}
        return {"COM_OF_LOSS_T": (self.cfg.com_of_loss_t_s, False), "COM_OBL_RC_ACT": (self.cfg.com_obl_rc_act, True),
                "MIS_TAKEOFF_ALT": (self.cfg.dynamics.default_takeoff_alt_m, False),
                "MAV_SYS_ID": (self.cfg.system_id, True), "MPC_TKO_SPEED": (self.cfg.dynamics.takeoff_speed_m_s, False)}

    def _param(self, name: str) -> float:
        return float(self._params[name][0])

    def _param_value(self, name: str) -> Any:
        names = list(self._params)
        value, is_int = self._params[name]
        wire, ptype = encode_param(self.p.kind, value, is_int)
        return self._encoder.param_value_encode(name.encode(), wire, ptype, len(names), names.index(name))

    def _on_param_request_list(self, msg: Any, link: MockLink) -> None:
        for name in self._params:
            link.send(self._param_value(name))

    def _on_param_request_read(self, msg: Any, link: MockLink) -> None:
        names = list(self._params)
        name = msg.param_id if msg.param_index < 0 else (names[msg.param_index] if msg.param_index < len(names) else "")
        if name in self._params:
            link.send(self._param_value(name))

    def _on_param_set(self, msg: Any, link: MockLink) -> None:
        if msg.param_id in self._params:
            is_int = self._params[msg.param_id][1]
            value = decode_param(self.p.kind, msg.param_value, msg.param_type)
            if param_in_range(msg.param_id, value, is_int):
                self._params[msg.param_id] = (value, is_int)
            else:  # refused: the reply carries the unchanged value, as ArduPilot and PX4 do
                self.rejected_inputs += 1
                self._statustext(f"Param {msg.param_id} = {value!r} out of range", mav.MAV_SEVERITY_WARNING)
            link.send(self._param_value(msg.param_id))
