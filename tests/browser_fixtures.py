"""Shared helpers of the viewer tests: a headless Chromium screenshot, robot pixels, a meshcat
server fixture and a decoder of the scene commands inside an exported HTML page."""

from __future__ import annotations

import base64
import contextlib
import os
import re
import shutil
import signal
import subprocess
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import umsgpack
from numpy.typing import NDArray
from PIL import Image

from armplan.viewer.meshcat_server import MeshcatServer

CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
    "--window-size=800,600",
)
CHROMIUM_TIMEOUT = 60.0
"""Bound on one Chromium run [s]."""
CHROMIUM_ATTEMPTS = 3
"""Chromium runs per screenshot at most: the first, and two more after a hang."""
ROBOT_PIXELS_MIN = 400
"""A screenshot with at least this many link-colored pixels shows the robot."""
EMPTY_PIXELS_MAX = 20
"""A scene without the robot has at most this many link-colored pixels."""


def chromium() -> str:
    """Path of Debian's ``chromium``; the test fails (it is not skipped) without it."""
    path = shutil.which("chromium")
    if path is None:
        pytest.fail("Debian's chromium is required: apt-get install -y chromium")
    return path


def _group_members(pgid: int) -> list[int]:
    """PIDs of the processes in process group ``pgid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        with contextlib.suppress(OSError, IndexError, ValueError):
            stat = (entry / "stat").read_text()
            fields = stat[stat.rindex(")") + 2 :].split()
            if int(fields[2]) == pgid and fields[0] != "Z":
                out.append(int(entry.name))
    return out


def screenshot(url: str, out: Path, budget_ms: int = 5000) -> NDArray[np.uint8]:
    """Load ``url`` in a fresh headless Chromium and return its 800×600 screenshot (RGB).

    Chromium runs in its own process group with a fresh profile; it is waited for with a
    timeout, then it and any process left in its group are killed by their PIDs. A Chromium
    that hangs (its virtual-time budget sometimes never ends on a loaded machine) is killed and
    started again, up to :data:`CHROMIUM_ATTEMPTS` times in all.
    """
    returncode: int | None = None
    for _ in range(CHROMIUM_ATTEMPTS):
        returncode = _shoot(url, out, budget_ms)
        if returncode is not None:
            break
    if returncode != 0 or not out.exists():
        pytest.fail(f"chromium exited with {returncode} and no screenshot of {url}")
    return np.asarray(Image.open(out).convert("RGB"), dtype=np.uint8)


def _shoot(url: str, out: Path, budget_ms: int) -> int | None:
    """One Chromium run writing ``out``: its exit code, or None if it hung and was killed."""
    profile = Path(tempfile.mkdtemp(prefix="armplan-chromium-"))
    proc = subprocess.Popen(
        [
            chromium(),
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={budget_ms}",
            f"--screenshot={out}",
            url,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        return proc.wait(CHROMIUM_TIMEOUT)
    except subprocess.TimeoutExpired:
        return None
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10.0)
        for pid in _group_members(proc.pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        shutil.rmtree(profile, ignore_errors=True)


@dataclass(frozen=True)
class RobotPixels:
    """Pixels of a screenshot in the two-link arm's link colors.

    The URDF colors are rgba 0.12 0.35 0.85 (link 1, blue) and 0.95 0.45 0.1 (link 2, orange);
    the masks accept them shaded by the lights and seen through the translucent obstacles.

    Attributes:
        link1: Mask of blue pixels, (H, W).
        link2: Mask of orange pixels, (H, W).
    """

    link1: NDArray[np.bool_]
    link2: NDArray[np.bool_]

    @classmethod
    def of(cls, image: NDArray[np.uint8]) -> RobotPixels:
        """The link masks of an RGB image."""
        r, g, b = (image[..., i].astype(int) for i in range(3))
        blue = (b > 120) & (b - r > 70) & (b - g > 35)
        orange = (r > 120) & (r - b > 70) & (r - g > 30) & (g - b > 10)
        return cls(blue, orange)

    @property
    def mask(self) -> NDArray[np.bool_]:
        """Pixels of either link."""
        return self.link1 | self.link2

    @property
    def count(self) -> int:
        """Number of robot pixels."""
        return int(self.mask.sum())

    def centroid_x(self) -> float:
        """Mean column of the link 2 pixels [px]."""
        cols = np.nonzero(self.link2)[1]
        return float(cols.mean()) if cols.size else float("nan")


@pytest.fixture(scope="module")
def meshcat_server() -> Iterator[MeshcatServer]:
    """A loopback meshcat server for the module, stopped (and checked stopped) afterwards."""
    server = MeshcatServer()
    try:
        yield server
    finally:
        server.close()
    assert not server.running


_COMMAND = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)')


def scene_commands(html: str) -> list[dict[str, Any]]:
    """The meshcat commands (decoded msgpack) embedded in a static HTML page, in order."""
    return [umsgpack.unpackb(base64.b64decode(m)) for m in _COMMAND.findall(html)]
