"""Pages of plans, each at its own address on 127.0.0.1, until they expire.

Real HTTP over loopback; the expiry follows a clock of the test's own, so that no check
depends on how fast the machine is.
"""

from __future__ import annotations

import http.client
import math
import os
import time
import urllib.error
import urllib.request
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from urllib.parse import urlsplit

import pytest
from test_viewer_server import listeners

from armplan.viewer.scene_pages import (
    PRUNE_INTERVAL_S,
    PageLimits,
    PageStatus,
    ScenePages,
    ScenePagesClosedError,
)

WAIT_S = 30.0
"""Bound on the wait for the server thread to delete an expired page's file [s]."""


@dataclass
class Clock:
    """A clock that moves only when the test moves it [s]."""

    now: float = 1000.0

    def __call__(self) -> float:
        return self.now


@dataclass(frozen=True)
class Answer:
    status: int
    content_type: str
    cache_control: str
    body: bytes


def fetch(url: str) -> Answer:
    try:
        with urllib.request.urlopen(url, timeout=10.0) as reply:
            headers, status, body = reply.headers, reply.status, reply.read()
    except urllib.error.HTTPError as error:
        headers, status, body = error.headers, error.code, error.read()
    return Answer(status, headers["Content-Type"], headers["Cache-Control"], body)


def page(tag: str) -> str:
    return f"<!DOCTYPE html><html><body><p>plan {tag}</p></body></html>"


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def pages(clock: Clock) -> Iterator[ScenePages]:
    with ScenePages(PageLimits(ttl_s=10.0, max_pages=3), clock) as kept:
        yield kept
    assert not kept.folder.exists()


def test_each_page_is_served_at_its_own_address(pages: ScenePages) -> None:
    first, second = pages.add(page("A")), pages.add(page("B").encode())
    assert first.url != second.url and first.scene_id != second.scene_id
    for kept in (first, second):
        url = urlsplit(kept.url)
        assert (url.scheme, url.hostname, url.port) == ("http", "127.0.0.1", pages.port)
        assert kept.url == f"{pages.url}{kept.scene_id}" and kept.ttl_s == 10.0
    a, b = fetch(first.url), fetch(second.url)
    assert (a.status, a.body) == (200, page("A").encode())
    assert (b.status, b.body) == (200, page("B").encode())
    assert a.content_type == "text/html; charset=utf-8" and a.cache_control == "no-store"
    assert fetch(f"{first.url}/?t=1").body == page("A").encode()  # a slash or query: the same
    connection = http.client.HTTPConnection("127.0.0.1", pages.port, timeout=10.0)
    try:
        connection.request("HEAD", urlsplit(first.url).path)
        head = connection.getresponse()
        assert (head.status, head.read()) == (200, b"")
        assert head.headers["Content-Length"] == str(len(page("A")))
    finally:
        connection.close()


def test_the_pages_listen_on_loopback_only(pages: ScenePages) -> None:
    mine = {lst.address for lst in listeners(os.getpid()) if lst.port == pages.port}
    assert mine == {"127.0.0.1"}


def test_a_page_expires_after_its_ttl(pages: ScenePages, clock: Clock) -> None:
    kept = pages.add(page("A"))
    file = pages.folder / f"{kept.scene_id}.html"
    clock.now += 10.0 - 1e-3
    assert fetch(kept.url).status == 200 and file.exists()
    clock.now += 1e-3
    gone = fetch(kept.url)
    assert (gone.status, gone.content_type, gone.cache_control) == (
        410,
        "text/html; charset=utf-8",
        "no-store",
    )
    text = gone.body.decode()
    assert "<title>armplan: scene expired</title>" in text
    assert f"The scene {kept.scene_id} was kept 10 s, or until 3 newer plans were drawn" in text
    assert pages.status(kept.scene_id) is PageStatus.EXPIRED
    assert not file.exists() and pages.count == 0


def test_the_oldest_pages_expire_first_beyond_the_bound(pages: ScenePages) -> None:
    kept = [pages.add(page(tag)) for tag in "ABCD"]
    assert [fetch(k.url).status for k in kept] == [410, 200, 200, 200]
    assert [pages.status(k.scene_id) for k in kept] == [PageStatus.EXPIRED] + 3 * [
        PageStatus.SERVED
    ]
    assert sorted(f.stem for f in pages.folder.iterdir()) == sorted(k.scene_id for k in kept[1:])
    fifth = pages.add(page("E"))
    assert [fetch(k.url).status for k in (*kept, fifth)] == [410, 410, 200, 200, 200]
    assert fetch(kept[2].url).body == page("C").encode()


def test_expired_files_are_deleted_without_a_request(pages: ScenePages, clock: Clock) -> None:
    pages.add(page("A"))
    clock.now += 11.0
    deadline = time.monotonic() + WAIT_S
    while any(pages.folder.iterdir()) and time.monotonic() < deadline:
        time.sleep(PRUNE_INTERVAL_S / 5)
    assert list(pages.folder.iterdir()) == []


def test_addresses_that_never_held_a_page_answer_404(pages: ScenePages) -> None:
    pages.add(page("A"))
    never = uuid.uuid4().hex
    for path in (f"/scenes/{never}", "/", "/scenes/", "/scenes/not-an-id", "/static/"):
        answer = fetch(f"http://127.0.0.1:{pages.port}{path}")
        assert answer.status == 404, path
        assert "<title>armplan: no such scene</title>" in answer.body.decode()
    assert pages.status(never) is PageStatus.UNKNOWN


def test_close_stops_serving_and_deletes_the_pages(clock: Clock) -> None:
    pages = ScenePages(PageLimits(), clock)
    kept = pages.add(page("A"))
    assert fetch(kept.url).status == 200
    pages.close()
    assert not pages.folder.exists()
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(kept.url, timeout=10.0)
    with pytest.raises(ScenePagesClosedError, match="closed"):
        pages.add(page("B"))
    pages.close()  # a second close is harmless


@pytest.mark.parametrize(
    ("ttl_s", "max_pages", "message"),
    [
        (0.0, 4, "it must be a finite number > 0"),
        (-1.0, 4, "it must be a finite number > 0"),
        (math.nan, 4, "it must be a finite number > 0"),
        (math.inf, 4, "it must be a finite number > 0"),
        (10.0, 0, "it must be an integer >= 1"),
        (10.0, True, "it must be an integer >= 1"),
    ],
)
def test_limits_say_what_is_allowed(ttl_s: float, max_pages: int, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        PageLimits(ttl_s, max_pages)


def test_default_limits() -> None:
    assert PageLimits() == PageLimits(600.0, 16)
