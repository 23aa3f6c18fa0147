"""The parameter protocol of one vehicle: PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET,
each answered with PARAM_VALUE (a refused PARAM_SET echoes the value kept, with a STATUSTEXT
saying why), on PX4's typed, bounded parameters (:mod:`sitl_sim.autopilot.params`).

It sees only the parameter store and the vehicle's outbox (:class:`sitl_sim.mavlink.views.Outbox`).
"""

from __future__ import annotations

from typing import Any

from sitl_sim.autopilot.codes import SEV_WARNING
from sitl_sim.autopilot.params import ParamStore, decode_value, param_name
from sitl_sim.mavlink.views import Outbox


class ParamService:
    """PARAM_* messages of one vehicle's parameter store."""

    def __init__(self, params: ParamStore, out: Outbox) -> None:
        self.params = params
        self.out = out

    def send_value(self, index: int) -> None:
        """PARAM_VALUE of parameter ``index``."""
        name, value, ptype = self.params.wire(index)
        mav = self.out.mav
        self.out.send(mav.param_value_encode(name, value, ptype, len(self.params), index))

    def on_list(self, msg: Any, t: float, wall: float) -> None:
        """PARAM_REQUEST_LIST: every parameter, in index order."""
        for i in range(len(self.params)):
            self.send_value(i)

    def on_read(self, msg: Any, t: float, wall: float) -> None:
        """PARAM_REQUEST_READ by name or index (an unknown one is not answered, as PX4)."""
        index = self.params.lookup(param_name(msg.param_id), int(msg.param_index))
        if index is not None:
            self.send_value(index)

    def on_set(self, msg: Any, t: float, wall: float) -> None:
        """PARAM_SET: the value is checked and stored, and echoed (the kept one if refused)."""
        name = param_name(msg.param_id)
        index = self.params.lookup(name, -1)
        if index is None:
            self.out.statustext(SEV_WARNING, f"Unknown parameter {name}")
            return
        problem = self.params.set(index, decode_value(float(msg.param_value), int(msg.param_type)))
        if problem is not None:
            self.out.statustext(SEV_WARNING, f"Param refused: {problem}")
        else:
            self.out.record("param_set", name=name, value=self.params.get(name))
        self.send_value(index)
