"""The stage products of one flow, opened: what the analysis and the figures read.

:class:`FlowData` replaces the dict of a run, its fields and its tracers that the analysis, the wall
test and the figures used to pass around: each attribute says what it holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import xarray as xr

from ..model.boundary import Boundary

__all__ = ["FlowData"]


@dataclass
class FlowData:
    """One flow of a reproduction, its products opened.

    Attributes
    ----------
    key, label:
        The flow's key (``tall-drain``) and the label its rows and figures carry.
    study_time:
        The time (tau after the flow starts) at which the study shows this flow.
    run:
        The open run (:class:`granel.Run`).
    cells, boxes:
        Fields of every frame on the 2.5d cells and on the 5d boxes.
    tracers:
        Tracer histories (:class:`granel.lagrangian.Tracers`), or None.
    boundary:
        The moving boundary left out of the statistics (:class:`granel.model.boundary.Boundary`: the
        push's frozen layer and block), or None.
    protocol:
        The flow protocol whose steady signal finds the steady window (a name of
        :data:`granel.model.flows.FLOW_PROTOCOLS` or a :class:`~granel.model.flows.FlowProtocol`);
        None: that of the study's flow of this key (:data:`granel.study.plans.FLOW_BY_KEY`).
    steady_times:
        ``(t_start, t_stop)`` (tau) of a steady window given by the user (``granel study --steady``)
        instead of detected, or None.
    """

    key: str
    label: str
    study_time: float
    run: object
    cells: xr.Dataset
    boxes: xr.Dataset
    tracers: xr.Dataset | None = None
    boundary: Boundary | None = None
    protocol: object = None
    steady_times: tuple[float, float] | None = None

    def close(self) -> None:
        self.run.close()
