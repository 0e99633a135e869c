"""``armplan serve``: its options, turned into :class:`service.server.ServiceOptions`."""

from __future__ import annotations

import argparse
import logging
import sys

from armplan.viewer.scene_pages import DEFAULT_MAX_PAGES, DEFAULT_TTL_S
from service.keys import DEFAULT_PREFIX
from service.session import DEFAULT_ENDPOINT


def add_serve_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``armplan serve``."""
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default: {DEFAULT_ENDPOINT} for a peer; "
        "taken by another service? choose another port, e.g. tcp/127.0.0.1:7448)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="router to connect to, repeatable (default: none)",
    )
    parser.add_argument(
        "--mode",
        choices=["peer", "client", "router"],
        help="zenoh mode (default: peer; client: every worker connects to --connect)",
    )
    parser.add_argument("--config", metavar="FILE.json5", help="zenoh config file (default: none)")
    parser.add_argument("--workers", type=int, default=1, help="planner processes")
    parser.add_argument("--prefix", default=DEFAULT_PREFIX, help="key prefix")
    parser.add_argument("--log-level", default="INFO", help="logging level")
    parser.add_argument(
        "--allow-urdf",
        action="append",
        metavar="DIR",
        help="let requests load URDF robots from files under DIR, repeatable (paths are "
        "resolved first: no symlink or .. leads out of DIR; default: none, robots by name only)",
    )
    parser.add_argument(
        "--scene-ttl",
        type=float,
        default=DEFAULT_TTL_S,
        metavar="S",
        help='how long the page of a plan drawn for "visualize" stays at its viewer_url [s]; '
        "then the address answers 410 Gone",
    )
    parser.add_argument(
        "--max-scenes",
        type=int,
        default=DEFAULT_MAX_PAGES,
        metavar="N",
        help="most pages of plans each worker keeps; a newer one expires the oldest first "
        "(a two-link page is about 1 MB, a Panda's 15 MB, in a temporary folder)",
    )


def run_serve(args: argparse.Namespace) -> int:
    """Run ``armplan serve`` until SIGINT or SIGTERM; the exit code."""
    from armplan.viewer.scene_pages import PageLimits
    from service.server import ServiceOptions, serve
    from service.session import SessionSettings

    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format="%(asctime)s armplan[%(process)d] %(levelname)s %(message)s",
    )
    if args.mode == "client" and not (args.connect or args.config):
        logging.error("--mode client needs --connect ENDPOINT (a router) or --config")
        return 2
    settings = SessionSettings.for_service(
        config_file=args.config,
        mode=args.mode,
        listen=tuple(args.listen) if args.listen else None,
        connect=tuple(args.connect) if args.connect else None,
    )
    try:
        options = ServiceOptions(
            settings,
            args.prefix,
            args.workers,
            args.log_level,
            allow_urdf=tuple(args.allow_urdf or ()),
            scenes=PageLimits(args.scene_ttl, args.max_scenes),
        )
    except ValueError as exc:
        logging.error("%s", exc)
        return 2
    return serve(options)
