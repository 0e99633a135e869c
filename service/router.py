"""A zenoh router from the Python package, for deployments and tests without ``zenohd``.

Run ``python -m service.router --listen tcp/127.0.0.1:7447``; it routes until SIGINT or
SIGTERM. Services (``armplan serve --mode client --connect ...``) and clients connect to it.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
from collections.abc import Sequence

from service.session import SessionOpenError, SessionSettings, open_session
from service.signals import StopRequest

LOG = logging.getLogger(__name__)


def run_router(settings: SessionSettings, stop: StopRequest | threading.Event) -> int:
    """Route until ``stop`` is set.

    Returns:
        The process exit code: 0 after a clean stop, 1 if the router could not open.
    """
    try:
        session = open_session(settings)
    except SessionOpenError as exc:
        LOG.error("cannot open the router: %s", exc)
        return 1
    LOG.info(
        "zenoh router %s listening on %s", session.zid(), ", ".join(settings.listen_endpoints())
    )
    try:
        stop.wait()
    finally:
        session.close()  # type: ignore[no-untyped-call]
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m service.router``."""
    parser = argparse.ArgumentParser(prog="python -m service.router", description=__doc__)
    parser.add_argument("--listen", action="append", required=True, metavar="ENDPOINT")
    parser.add_argument("--connect", action="append", metavar="ENDPOINT", help="other routers")
    parser.add_argument("--config", metavar="FILE.json5", help="zenoh config file")
    args = parser.parse_args(argv)
    logging.basicConfig(level="INFO", format="%(asctime)s router %(levelname)s %(message)s")
    settings = SessionSettings.for_service(
        config_file=args.config,
        mode="router",
        listen=tuple(args.listen),
        connect=tuple(args.connect) if args.connect else None,
    )
    stop = StopRequest()
    with stop.handling_signals():
        return run_router(settings, stop)


if __name__ == "__main__":
    sys.exit(main())
