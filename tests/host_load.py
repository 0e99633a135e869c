"""Clients under load, run inside a test's client namespace; what happens, as JSON lines.

``python tests/host_load.py --connect tcp/198.18.1.1:7447 --clients 4 --requests 50 --gate 25``
runs the clients in threads, each with its own :class:`clients.PlanClient`, once two workers
are live. Each request is a small plan of the point robot in the sphere world. Every line on
standard output is one JSON object with an ``event``:

- ``ready``: two workers are live (``workers``: their pids by id);
- ``workers``: the live workers changed (``workers``: their ids);
- ``answer``: a plan came back (``client``, ``index``, ``id``, ``worker``, ``t`` on the
  monotonic clock [s]);
- ``error``: a request failed (``client``, ``index``, ``code``, ``message``, ``t``);
- ``gate``: a client reached request ``--gate`` and waits for a ``go`` line on standard input;
- ``done``: a client sent all its requests (``client``, ``retries``);
- ``health``: after every client is done, the workers' pids by id.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any, Final

import planners
from clients import ClientError, PlanClient, PlanError, ServiceUnavailableError

WAIT_S: Final = 60.0
"""Longest wait for the workers and for the ``go`` line [s]."""
WATCH_S: Final = 0.02
"""How often the live workers are looked at [s]."""

WORLD = planners.load_world("sphereworld")
STARTS: Final = WORLD.starts[:, :2].tolist()
GOALS: Final = WORLD.goals[:, :2].tolist()


def request(client: int, index: int) -> dict[str, Any]:
    """A small, quick plan: the point robot from one of the world's starts, 60 steps."""
    number = client * 1000 + index
    return {
        "robot": "point",
        "planner": "potential",
        "start": STARTS[number % len(STARTS)],
        "goal": GOALS[number % len(GOALS)],
        "nb_steps": 60,
        "id": f"c{client}-r{index}",
    }


class Report:
    """Writes the events, one JSON line each, from any thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()

    def __call__(self, event: str, **fields: Any) -> None:
        line = json.dumps({"event": event, **fields})
        with self._lock:
            sys.stdout.write(line + "\n")
            sys.stdout.flush()


def run_client(args: argparse.Namespace, index: int, report: Report, go: threading.Event) -> None:
    """Send one client's requests, reporting each answer or error."""
    with PlanClient(args.connect, timeout=args.timeout, attempts=args.attempts) as client:
        client.workers(2, timeout=WAIT_S)
        for i in range(args.requests):
            if i == args.gate:
                report("gate", client=index)
                go.wait(WAIT_S)
            try:
                reply = client.plan(request(index, i))
            except (PlanError, ServiceUnavailableError) as exc:
                report("error", client=index, index=i, code=exc.code.value, message=str(exc))
            except ClientError as exc:
                report("error", client=index, index=i, code=None, message=str(exc))
            else:
                report(
                    "answer",
                    client=index,
                    index=i,
                    id=reply.id,
                    worker=reply.worker,
                    t=time.monotonic(),
                )
        report("done", client=index, retries=client.retries)


def watch(probe: PlanClient, report: Report, stop: threading.Event) -> None:
    """Report every change of the live workers until ``stop``."""
    seen: list[str] | None = None
    while not stop.wait(WATCH_S):
        live = probe.workers()
        if live != seen:
            report("workers", workers=live)
            seen = live


def read_go(go: threading.Event) -> None:
    """Set ``go`` when a ``go`` line arrives on standard input."""
    for line in sys.stdin:
        if line.strip() == "go":
            go.set()
            return


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: run the clients, then report the workers' health."""
    parser = argparse.ArgumentParser(prog="python tests/host_load.py")
    parser.add_argument("--connect", required=True, help="the router (default: none, required)")
    parser.add_argument("--clients", type=int, default=4, help="client threads (default: 4)")
    parser.add_argument(
        "--requests", type=int, default=50, help="requests per client (default: 50)"
    )
    parser.add_argument(
        "--gate", type=int, default=-1, help="request index to wait at for 'go' (default: -1)"
    )
    parser.add_argument(
        "--timeout", type=float, default=20.0, help="per-attempt timeout [s] (default: 20)"
    )
    parser.add_argument("--attempts", type=int, default=4, help="attempts (default: 4)")
    args = parser.parse_args(argv)
    report = Report()
    go = threading.Event()
    threading.Thread(target=read_go, args=(go,), daemon=True).start()
    stop = threading.Event()
    with PlanClient(args.connect) as probe:
        if len(probe.workers(2, timeout=WAIT_S)) < 2:
            report("error", client=None, index=None, code=None, message="no two workers")
            return 1
        report("ready", workers={h.worker: h.pid for h in probe.health()})
        watcher = threading.Thread(target=watch, args=(probe, report, stop), daemon=True)
        watcher.start()
        threads = [
            threading.Thread(target=run_client, args=(args, c, report, go))
            for c in range(args.clients)
        ]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        stop.set()
        watcher.join()
        report("health", workers={h.worker: h.pid for h in probe.health()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
