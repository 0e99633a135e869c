"""Robots as URDF loaded into Pinocchio, by name or file.

A robot owns its model, data and geometry; its kinematics come back as a read-only state, and
the whole body's signed distances to obstacles come from coal. The lowest layer: it imports no
other package of the project.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import lazy_loader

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

__getattr__, __dir__, _ = lazy_loader.attach(
    __name__,
    submodules=[
        "attachments",
        "catalog",
        "distance_text",
        "erd",
        "exceptions",
        "outlines",
        "robot",
        "scene",
    ],
    submod_attrs={
        "attachments": ["AttachedObject", "AttachedShape", "CollisionRules"],
        "catalog": [
            "REGISTRY",
            "URDF_DIR",
            "CollisionModel",
            "RobotSpec",
            "load",
            "load_urdf",
            "names",
        ],
        "exceptions": [
            "AttachmentError",
            "ConfigurationError",
            "DuplicateObjectIdError",
            "FixedJointError",
            "FixedJointLimitError",
            "NonFiniteError",
            "OutOfLimitsError",
            "RobotDataError",
            "RobotError",
            "StaleStateError",
            "UnknownCollisionModelError",
            "UnknownFixedJointError",
            "UnknownFrameError",
            "UnknownLinkError",
            "UnknownObjectNameError",
            "UnknownRobotError",
            "WrongDimensionError",
        ],
        "robot": [
            "URDF_COLLISION_MODEL",
            "KinematicState",
            "LockedJoint",
            "Robot",
            "RobotInfo",
            "RobotVariant",
            "frame_jacobian",
        ],
        "scene": [
            "UNCHECKED_DISTANCE",
            "BodyDistances",
            "BodyScene",
            "Enclosure",
            "ObstacleGeometry",
        ],
    },
)
"""Public names and submodules, imported when first read: importing the package imports none
of its modules."""
