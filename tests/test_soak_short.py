"""The soak's short version: 60 s of mixed load on two workers, judged as the long run is.

``benchmarks/soak.py`` starts ``armplan serve --workers 2`` on a free loopback port and loads it
from four clients; here it runs for 60 s (warm-up 40 s, windows 40–50 s and 50–60 s) and every
one of its checks must pass. The judging itself is checked first on made-up readings, so that a soak
that grows, leaks descriptors or slows down is seen to fail.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest
from benchmark_modules import load

from service.protocol import HealthReply

SOAK = load("soak")


def readings(rss: list[float], fds: int = 30, threads: int = 20) -> list[Any]:
    """One reading a second, ``rss`` in MiB."""
    return [SOAK.Sample(float(t), int(r * 2**20), fds, threads) for t, r in enumerate(rss)]


def verdicts(checks: list[Any]) -> dict[str, bool]:
    return {c.name: c.passed for c in checks}


def test_the_windows_of_the_long_and_the_short_run() -> None:
    long, short = SOAK.Windows.of(600.0, None, None), SOAK.Windows.of(60.0, None, None)
    assert (long.warm_up, long.first, long.last) == (120.0, (120.0, 180.0), (540.0, 600.0))
    assert (short.warm_up, short.first, short.last) == (40.0, (40.0, 50.0), (50.0, 60.0))
    with pytest.raises(ValueError, match="do not fit"):
        SOAK.Windows.of(30.0, 12.0, 10.0)


def test_growth_leaks_and_slowdowns_fail_their_checks() -> None:
    windows = SOAK.Windows.of(60.0, None, None)
    flat = readings([500.0] * 60)
    assert all(verdicts(SOAK.process_checks("w", flat, windows)).values())
    grown = readings([500.0] * 50 + [551.0] * 10)  # +10.2 % in the last window
    assert verdicts(SOAK.process_checks("w", grown, windows)) == {
        "RSS growth": False,
        "fds flat": True,
        "threads flat": True,
    }
    leaky = flat[:50] + readings([500.0] * 60, fds=39, threads=23)[50:]
    assert verdicts(SOAK.process_checks("w", leaky, windows)) == {
        "RSS growth": True,
        "fds flat": False,
        "threads flat": False,
    }

    def calls(first_ms: float, last_ms: float) -> list[Any]:
        return [
            SOAK.Call("filter", t / 10, (first_ms if t < 500 else last_ms) / 1e3, None, "ok")
            for t in range(600)
        ]

    assert SOAK.latency_check(calls(100.0, 150.0), windows).passed
    assert not SOAK.latency_check(calls(100.0, 151.0), windows).passed
    failed = [*calls(1.0, 1.0), SOAK.Call("bad request", 30.0, 0.01, "no reply", "lost")]
    assert verdicts(SOAK.reply_checks(failed)) == {
        "replies as documented": False,
        "coverage": False,
    }


def test_pool_threads_and_retried_attempts_are_judged_at_their_cause() -> None:
    windows = SOAK.Windows.of(60.0, None, None)
    busy = [SOAK.Sample(float(t), 500 * 2**20, 30, 11, 9 if t < 50 else 16) for t in range(60)]
    assert verdicts(SOAK.process_checks("supervisor", busy, windows))["threads flat"]
    assert SOAK.read_process(os.getpid(), 0.0).threads >= 1

    def health(answered: int, rejected: int, pending: int = 0) -> Any:
        return HealthReply(status="ok", worker="w", pid=1, host="h", uptime_s=1.0,
                           pending=pending, answered=answered, rejected=rejected)  # fmt: skip

    def counted(after: Any, *calls: Any) -> bool:
        checks = verdicts(SOAK.worker_checks([health(0, 0)], [after], list(calls)))
        return checks["requests counted"]

    plain = SOAK.Call("potential", 1.0, 0.1, None, "converged", 1, 0)
    retried = SOAK.Call("potential", 2.0, 0.1, None, "converged", 1, 0, 1)
    assert counted(health(1, 0), plain)
    assert not counted(health(2, 0), plain)  # a count without a retry to explain it
    assert not counted(health(1, 0, pending=1), plain)  # read while a request is held
    assert counted(health(3, 0), plain, retried)  # the given-up attempt ended on its worker
    assert counted(health(2, 0), plain, retried)  # or never reached one
    assert not counted(health(4, 0), plain, retried)
    assert not counted(health(1, 0), plain, retried)


def test_every_option_says_its_default() -> None:
    for action in SOAK.parser()._actions:
        if action.option_strings and action.dest != "help":
            assert "default: " in action.help, action.option_strings


def test_sixty_seconds_of_mixed_load_pass_every_check(tmp_path: Path) -> None:
    log = tmp_path / "service.log"
    result = SOAK.run_soak(SOAK.SoakOptions(duration=60.0, log=log))
    report = "\n".join(
        f"{c.name} {c.subject}: {c.figure} (limit {c.limit}) {'ok' if c.passed else 'FAILED'}"
        for c in result.checks
    )
    assert result.passed, "\n".join([report, *SOAK.failures(result), log.read_text()[-3000:]])
    judged = {(c.name, c.subject) for c in result.checks}
    for process in ("worker 0", "worker 1", "supervisor"):
        assert {("RSS growth", process), ("fds flat", process), ("threads flat", process)} <= judged
        assert len(result.samples[process]) >= 50  # read every second for 60 s
    # The short run's 10 s windows hold too few calls for a p99: their p95 is compared.
    assert {("p95 latency", "every request"), ("requests counted", "workers")} <= judged
    codes = {c.outcome for c in result.calls if c.kind == "bad request"}
    assert len(codes) >= 8, codes  # the bad requests got their distinct codes
    assert all(not SOAK.is_alive(pid) for pid in result.pids.values())
