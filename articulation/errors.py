"""The one error hierarchy of artimap.

Every class also subclasses the matching builtin, so ``except ValueError`` keeps working.
"""

from __future__ import annotations

__all__ = [
    "ArtimapError",
    "DegenerateDataError",
    "FitWarning",
    "InvalidInputError",
    "NotFoundError",
    "RobotLinkError",
    "ShapeViolationError",
    "StoreError",
]


class ArtimapError(Exception):
    """Base for every error artimap raises."""


class InvalidInputError(ArtimapError, ValueError):
    """An argument has the wrong shape, a NaN, or a value out of range."""


class DegenerateDataError(ArtimapError, ValueError):
    """Too little (or too degenerate) data to fit or decide anything."""


class ShapeViolationError(ArtimapError, ValueError):
    """SHACL rejected a write; the map is unchanged."""


class NotFoundError(ArtimapError, KeyError):
    """A named thing (object, handle, map, kitchen) does not exist."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it plain
        return str(self.args[0]) if self.args else ""


class StoreError(ArtimapError, OSError):
    """A store could not be opened, read or written."""


class RobotLinkError(ArtimapError, ConnectionError):
    """The robot, simulator or zenoh peer is unreachable."""


class FitWarning(UserWarning):
    """A fit converged poorly or rests on little evidence."""
