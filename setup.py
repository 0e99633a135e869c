"""Build of the compiled extensions against Pinocchio, coal and Boost.Python.

``planners._native`` runs the planners' step loops and the QP solve scheme; ``robots._scene``
the per-step work of the whole-body distances; ``armplan.trajectories._advance`` the conservative
advancement that certifies trajectories; ``armplan.rrt._sampling`` the collision checks built for
sampling and the compiled RRT-Connect over them. Their shared C++ lives in ``include/``.

The headers and libraries come from the ``pin`` wheel's ``cmeel.prefix`` (a build requirement
in ``pyproject.toml``); at run time the same libraries are already loaded by ``import
pinocchio``, which :mod:`planners.compiled` does first. OSQP's C API is read from the library
the ``osqp`` package loads (its public headers come with that wheel too).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from setuptools import Extension, setup


def _cmeel_prefix() -> Path:
    """The ``cmeel.prefix`` folder of the installed ``pin`` wheel."""
    for entry in sys.path:
        prefix = Path(entry) / "cmeel.prefix"
        if (prefix / "include" / "pinocchio").is_dir():
            return prefix
    raise SystemExit("building armplan needs the pin wheel (Pinocchio headers in cmeel.prefix)")


def _osqp_headers() -> Path:
    """The public C headers that the osqp wheel ships (with its code generator)."""
    for entry in sys.path:
        headers = Path(entry) / "osqp" / "codegen" / "codegen_src" / "inc" / "public"
        if (headers / "osqp_api_types.h").is_file():
            return headers
    raise SystemExit("building armplan needs the osqp wheel (OSQP's public headers)")


PREFIX = _cmeel_prefix()
PY = f"{sys.version_info.major}{sys.version_info.minor}"

COMMON_DEFINES = [
    ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None),
    ("BOOST_PYTHON_MAX_ARITY", "20"),
    ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
    ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
    ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
    ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
    ("COAL_BACKWARD_COMPATIBILITY_WITH_HPP_FCL", None),
    ("COAL_HAS_OCTOMAP", None),
    ("COAL_HAVE_OCTOMAP", None),
    ("OCTOMAP_MAJOR_VERSION", "1"),
    ("OCTOMAP_MINOR_VERSION", "10"),
    ("OCTOMAP_PATCH_VERSION", "0"),
]
"""The compile definitions of the pin wheel's CMake targets (pinocchio, coal)."""


def _extension(
    name: str,
    source: str,
    libraries: list[str],
    defines: list[tuple[str, str | None]],
) -> Extension:
    """A C++ extension built against the pin wheel's Pinocchio, coal, Eigen and Boost.Python."""
    return Extension(
        name,
        sources=[source],
        include_dirs=[
            str(PREFIX / "include"),
            str(PREFIX / "include" / "eigen3"),
            str(_osqp_headers()),
            "include",
        ],
        library_dirs=[str(PREFIX / "lib")],
        libraries=[*libraries, "coal", f"boost_python{PY}"],
        define_macros=COMMON_DEFINES + defines,
        # No -march: the wheels' Eigen objects are laid out for the baseline x86-64 alignment.
        extra_compile_args=[
            "-std=c++17",
            "-O3",
            "-fvisibility=hidden",
            "-Wno-deprecated-declarations",
        ],
        runtime_library_dirs=["$ORIGIN/../cmeel.prefix/lib"],
        language="c++",
    )


# GeometryData's layout depends on PINOCCHIO_WITH_COLLISION: both extensions read it (the
# whole-body rows of include/armplan/body_rows.hpp), defined as the wheel's
# pinocchio_collision target defines it.
COLLISION = [("PINOCCHIO_WITH_COLLISION", None), ("PINOCCHIO_WITH_HPP_FCL", None)]
LIBRARIES = ["pinocchio_collision", "pinocchio_default"]

native = _extension("planners._native", "planners/_native.cpp", [*LIBRARIES, "dl"], COLLISION)
scene = _extension("robots._scene", "robots/_scene.cpp", [*LIBRARIES, "dl"], COLLISION)
advance = _extension(
    "armplan.trajectories._advance",
    "armplan/trajectories/_advance.cpp",
    [*LIBRARIES, "dl"],
    COLLISION,
)
sampling = _extension(
    "armplan.rrt._sampling", "armplan/rrt/_sampling.cpp", [*LIBRARIES, "dl"], COLLISION
)

# The extensions compile side by side, one per core.
setup(
    ext_modules=[native, scene, advance, sampling],
    options={"build_ext": {"parallel": os.cpu_count() or 1}},
)
