"""Robots as URDF loaded into Pinocchio, by name or file.

A robot owns its model, data and geometry; its kinematics come back as a read-only state, and
the whole body's signed distances to obstacles come from coal. The lowest layer: it imports no
other package of the project.
"""

from __future__ import annotations

from importlib import import_module
from importlib.util import find_spec
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from robots.attachments import AttachedObject, AttachedShape, CollisionRules
    from robots.catalog import (
        REGISTRY,
        URDF_DIR,
        CollisionModel,
        RobotSpec,
        load,
        load_urdf,
        names,
    )
    from robots.exceptions import (
        AttachmentError,
        ConfigurationError,
        DuplicateObjectIdError,
        FixedJointError,
        FixedJointLimitError,
        NonFiniteError,
        OutOfLimitsError,
        RobotDataError,
        RobotError,
        StaleStateError,
        UnknownCollisionModelError,
        UnknownFixedJointError,
        UnknownFrameError,
        UnknownLinkError,
        UnknownObjectNameError,
        UnknownRobotError,
        WrongDimensionError,
    )
    from robots.robot import (
        URDF_COLLISION_MODEL,
        KinematicState,
        LockedJoint,
        Robot,
        RobotInfo,
        RobotVariant,
        frame_jacobian,
    )
    from robots.scene import (
        UNCHECKED_DISTANCE,
        BodyDistances,
        BodyScene,
        Enclosure,
        ObstacleGeometry,
    )

_EXPORTS: dict[str, str] = {
    "AttachedObject": "robots.attachments",
    "AttachedShape": "robots.attachments",
    "CollisionRules": "robots.attachments",
    "REGISTRY": "robots.catalog",
    "URDF_DIR": "robots.catalog",
    "CollisionModel": "robots.catalog",
    "RobotSpec": "robots.catalog",
    "load": "robots.catalog",
    "load_urdf": "robots.catalog",
    "names": "robots.catalog",
    "AttachmentError": "robots.exceptions",
    "ConfigurationError": "robots.exceptions",
    "DuplicateObjectIdError": "robots.exceptions",
    "FixedJointError": "robots.exceptions",
    "FixedJointLimitError": "robots.exceptions",
    "NonFiniteError": "robots.exceptions",
    "OutOfLimitsError": "robots.exceptions",
    "RobotDataError": "robots.exceptions",
    "RobotError": "robots.exceptions",
    "StaleStateError": "robots.exceptions",
    "UnknownCollisionModelError": "robots.exceptions",
    "UnknownFixedJointError": "robots.exceptions",
    "UnknownFrameError": "robots.exceptions",
    "UnknownLinkError": "robots.exceptions",
    "UnknownObjectNameError": "robots.exceptions",
    "UnknownRobotError": "robots.exceptions",
    "WrongDimensionError": "robots.exceptions",
    "URDF_COLLISION_MODEL": "robots.robot",
    "KinematicState": "robots.robot",
    "LockedJoint": "robots.robot",
    "Robot": "robots.robot",
    "RobotInfo": "robots.robot",
    "RobotVariant": "robots.robot",
    "frame_jacobian": "robots.robot",
    "UNCHECKED_DISTANCE": "robots.scene",
    "BodyDistances": "robots.scene",
    "BodyScene": "robots.scene",
    "Enclosure": "robots.scene",
    "ObstacleGeometry": "robots.scene",
}
"""Public name → the module that defines it, imported when first read: importing the package
imports none of its modules."""

__all__ = [
    "REGISTRY",
    "UNCHECKED_DISTANCE",
    "URDF_COLLISION_MODEL",
    "URDF_DIR",
    "AttachedObject",
    "AttachedShape",
    "AttachmentError",
    "BodyDistances",
    "BodyScene",
    "CollisionModel",
    "CollisionRules",
    "ConfigurationError",
    "DuplicateObjectIdError",
    "Enclosure",
    "FixedJointError",
    "FixedJointLimitError",
    "KinematicState",
    "LockedJoint",
    "NonFiniteError",
    "ObstacleGeometry",
    "OutOfLimitsError",
    "Robot",
    "RobotDataError",
    "RobotError",
    "RobotInfo",
    "RobotSpec",
    "RobotVariant",
    "StaleStateError",
    "UnknownCollisionModelError",
    "UnknownFixedJointError",
    "UnknownFrameError",
    "UnknownLinkError",
    "UnknownObjectNameError",
    "UnknownRobotError",
    "WrongDimensionError",
    "frame_jacobian",
    "load",
    "load_urdf",
    "names",
]


def __getattr__(name: str) -> Any:
    """Import a public name, or a submodule, on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        if find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        return import_module(f"{__name__}.{name}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
