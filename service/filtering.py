"""Answering filter queries and stream states, without any transport.

A :class:`FilterEngine` owns robots of its own (a :class:`service.planning.PlanExecutor` that
never plans, so that a filter never touches the planning thread's Pinocchio data) and keeps
the last :data:`FILTER_CACHE_SIZE` filters built, by robot, world (a shared world by version)
and rows' settings: a filter query of a known setting costs one evaluation of the rows and,
when the reference breaks one, one small QP. Every call takes the engine's lock (zenoh may
call from several threads).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Final, Literal, TypedDict

import numpy as np
from numpy.typing import NDArray
from pydantic_core import to_json

import planners
import robots
from service.collisions import check_names
from service.filter_protocol import (
    CommandStatusName,
    FilterFields,
    FilterReference,
    FilterReply,
    FilterRequest,
    FilterRowReply,
)
from service.planning import PlanExecutor, parse_message
from service.protocol import WorldVersion
from service.urdf_robots import UrdfAccess
from service.worlds import SharedWorld, WorldStore

FloatArray = NDArray[np.float64]

FILTER_CACHE_SIZE: Final = 16
"""How many filters an engine keeps built (last used first)."""


@dataclass(frozen=True)
class BuiltFilter:
    """A filter of one setting, and what its answers say of it.

    Attributes:
        filter: The filter.
        robot: The robot's name in replies.
        shared: The shared world's version it was built in, or ``None``.
    """

    filter: planners.SafetyFilter
    robot: str
    shared: SharedWorld | None


class FilterEngine:
    """Answers filter queries and states for one worker.

    Args:
        worker_id: Id written in every reply.
        worlds: The worker's shared worlds.
        urdf: The folders whose URDF files requests may use.
    """

    def __init__(self, worker_id: str, worlds: WorldStore, urdf: UrdfAccess | None = None) -> None:
        self.worker_id = worker_id
        self._robots = PlanExecutor(worker_id, urdf=urdf, worlds=worlds)
        self._filters: OrderedDict[tuple[object, ...], BuiltFilter] = OrderedDict()
        self.lock = threading.Lock()

    def filter_for(self, fields: FilterFields) -> BuiltFilter:
        """The filter of a request's setting, built once (the caller holds :attr:`lock`).

        Raises:
            robots.RobotError: Unknown robot.
            planners.PlannerError: Unknown world, or a setting the filter cannot use.
        """
        robot = self._robots.robot_of(fields)
        world, shared = self._robots.world_entry(fields.world)
        check_names(robot, world)
        protect = planners.Protect.parse(fields.protect or robot.default_protect)
        margin = fields.margin if fields.margin is not None else (
            planners.SPATIAL_MARGIN if robot.spatial else 0.0
        )  # fmt: skip
        self_collision = robot.spatial if fields.self_collision is None else fields.self_collision
        # By identity: a world is built once per content (shipped, inline) or version (shared),
        # and a kept filter holds its robot and world, so their ids are not reused meanwhile.
        key = (
            id(robot), id(world), protect, margin, self_collision, fields.cbf_rate,
            fields.velocity_scale,
        )  # fmt: skip
        built = self._filters.get(key)
        if built is not None and built.filter.robot is robot and built.filter.world is world:
            self._filters.move_to_end(key)
            return built
        made = planners.SafetyFilter(
            robot,
            world,
            protect=protect,
            margin=margin,
            self_collision=self_collision,
            cbf_rate=fields.cbf_rate,
            velocity_limits=robot.velocity_limits * fields.velocity_scale,
        )
        name = fields.robot if isinstance(fields.robot, str) else fields.robot.name
        built = self._filters[key] = BuiltFilter(made, name, shared)
        while len(self._filters) > FILTER_CACHE_SIZE:
            self._filters.popitem(last=False)
        return built

    @staticmethod
    def compute(built: BuiltFilter, reference: FilterReference) -> planners.FilterResult:
        """The filter's answer at a reference (the caller holds :attr:`lock`).

        Raises:
            robots.ConfigurationError: ``q`` or the reference of the wrong size, or not finite.
        """
        filt = built.filter
        robot = filt.robot
        q = _sized(reference.q, robot.nq, "q")
        if reference.qdot_ref is not None:
            return filt.compute(q, qdot_ref=_sized(reference.qdot_ref, robot.nv, "qdot_ref"))
        tool = np.asarray(reference.tool_velocity, dtype=float)
        if not robot.spatial and tool.size == 6:
            raise robots.WrongDimensionError("tool_velocity", 3, 6)
        return filt.compute(q, tool=tool)

    def answer(self, payload: bytes) -> FilterReply:
        """Validate and answer one filter query.

        Raises:
            Exception: Any failure; :func:`service.errors.error_detail` gives its code.
        """
        return FilterReply.model_construct(**self.reply_fields(payload))

    def answer_json(self, payload: bytes) -> bytes:
        """The JSON of :meth:`answer`, byte for byte its ``model_dump_json()``.

        Raises:
            Exception: Any failure; :func:`service.errors.error_detail` gives its code.
        """
        return to_json(self.reply_fields(payload), inf_nan_mode="null")

    def reply_fields(self, payload: bytes) -> ReplyFields:
        """Validate and answer one filter query: the fields of its reply, in the reply's order.

        Raises:
            Exception: Any failure; :func:`service.errors.error_detail` gives its code.
        """
        began = time.perf_counter()
        request = parse_message(payload, FilterRequest)
        with self.lock:
            built = self.filter_for(request)
            result = self.compute(built, request)
        fields: ReplyFields = {
            **answer_fields(result, built),
            "version": 1,
            "id": request.id,
            "robot": built.robot,
            "qdot_ref": result.qdot_ref.tolist(),
            "margin": built.filter.margin,
            "iterations": result.iterations,
            "filter_time_s": time.perf_counter() - began,
            "worker": self.worker_id,
        }
        return fields


class AnswerFields(TypedDict):
    """The fields of a :class:`service.filter_protocol.FilterAnswer`."""

    status: CommandStatusName
    qdot: list[float]
    active: list[FilterRowReply]
    h_min: float | None
    closest: str
    reason: str
    world_version: WorldVersion | None


class ReplyFields(AnswerFields):
    """The fields of a :class:`service.filter_protocol.FilterReply`, in its order."""

    version: Literal[1]
    id: str | None
    robot: str
    qdot_ref: list[float]
    margin: float
    iterations: int
    filter_time_s: float
    worker: str


def answer_fields(result: planners.FilterResult, built: BuiltFilter) -> AnswerFields:
    """The :class:`service.filter_protocol.FilterAnswer` fields of a filter's result.

    Every value has its field's type already: replies are built with ``model_construct``.
    """
    fields: AnswerFields = {
        "status": result.status.value,
        "qdot": result.qdot.tolist(),
        "active": [
            FilterRowReply.model_construct(kind=row.kind.value, label=row.label, h=row.h)
            for row in result.active
        ],
        "h_min": result.h_min if np.isfinite(result.h_min) else None,
        "closest": result.closest,
        "reason": result.reason,
        "world_version": None if built.shared is None else built.shared.stamp,
    }
    return fields


def _sized(values: list[float], size: int, field: str) -> FloatArray:
    """``values`` as an array of ``size``.

    Raises:
        robots.WrongDimensionError: Another number of values.
    """
    if len(values) != size:
        raise robots.WrongDimensionError(field, size, len(values))
    return np.asarray(values, dtype=float)
