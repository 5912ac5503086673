"""Tasks on a robot through the map: resolving requests, and the simulated robot's executor."""

from __future__ import annotations

from articulation.errors import NotFoundError
from knowledge import SemanticMap
from robot_iface.service._sparql import ServiceError
from robot_iface.service._tasks import TaskRequest

__all__ = ["resolve_object"]

#: How far (metres) a designated point may be from the nearest object's front.
MAX_POINT_DISTANCE_M = 1.0


def resolve_object(
    smap: SemanticMap, request: TaskRequest, *, max_distance_m: float = MAX_POINT_DISTANCE_M
) -> str:
    """The IRI of the articulated object a task request means.

    The IRI travels as a typed value (``get_object``), never as query text.

    Raises
    ------
    ServiceError
        ``unknown_object``: no such articulated object, or none within ``max_distance_m``
        of the designated point.
    """
    if request.object is not None:
        try:
            smap.get_object(request.object)
        except NotFoundError:
            raise ServiceError(
                "unknown_object", f"no articulated object <{request.object}> in the map", status=404
            ) from None
        except ValueError as exc:
            raise ServiceError("bad_request", f"bad object IRI: {exc}") from None
        return request.object
    if request.point is None:  # pragma: no cover - parse_task_request forbids it
        raise ServiceError("bad_request", 'a task request needs "object" or "point"')
    near = smap.nearest_object(list(request.point))
    if near is None or near.distance > max_distance_m:
        where = "" if near is None else f" (the nearest is {near.distance:.2f} m away)"
        raise ServiceError(
            "unknown_object",
            f"no articulated object within {max_distance_m:g} m of {list(request.point)}{where}",
            status=404,
        )
    return near.object
