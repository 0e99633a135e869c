"""The secured deployment of ``deploy/`` rendered for a test: its ports and fresh credentials.

The committed files under ``deploy/`` are templates. :func:`render` reads one with zenoh,
overrides what an operator would fill in (endpoints, dictionary file, user and password) and
writes the result to the test's temporary directory. Passwords are drawn from :mod:`secrets`
for each run; none is ever written outside that directory.
"""

from __future__ import annotations

import json
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import zenoh

DEPLOY_DIR: Final = Path(__file__).resolve().parent.parent / "deploy"
"""The committed templates."""
WORKER_USER: Final = "armplan-worker"
"""The user the router's access control lets serve the planning keys."""
CLIENT_USER: Final = "armplan-client"
"""The user the router's access control lets query the planning keys."""


def render(template: str, out: Path, overrides: dict[str, Any]) -> Path:
    """Write ``deploy/<template>.json5`` with ``overrides`` (zenoh config paths) to ``out``."""
    config = zenoh.Config.from_file(str(DEPLOY_DIR / f"{template}.json5"))
    for key, value in overrides.items():
        config.insert_json5(key, json.dumps(value))
    out.write_text(str(config))
    out.chmod(0o600)
    return out


@dataclass
class Deployment:
    """Rendered config files of one router and its nodes, with their credentials.

    Attributes:
        directory: Where the files are written.
        endpoint: The router's loopback endpoint.
        passwords: Password of every user in the router's dictionary file.
    """

    directory: Path
    endpoint: str
    passwords: dict[str, str] = field(default_factory=dict)

    @classmethod
    def create(cls, directory: Path, endpoint: str, users: list[str]) -> Deployment:
        """Fresh passwords for ``users``, their dictionary file, and the router's config."""
        deployment = cls(directory, endpoint, {u: secrets.token_urlsafe(24) for u in users})
        dictionary = directory / "zenoh-users.txt"
        dictionary.write_text("".join(f"{u}:{p}\n" for u, p in deployment.passwords.items()))
        dictionary.chmod(0o600)
        render(
            "router",
            deployment.router_config,
            {
                "listen/endpoints": [endpoint],
                "transport/auth/usrpwd/dictionary_file": str(dictionary),
            },
        )
        return deployment

    @property
    def router_config(self) -> Path:
        """The router's config file."""
        return self.directory / "router.json5"

    def node_config(self, user: str, template: str = "client", password: str | None = None) -> Path:
        """The config file of a node (``worker`` or ``client`` template) logging in as ``user``.

        Args:
            user: User name presented to the router.
            template: ``worker`` or ``client``.
            password: The password presented; the user's own if omitted.
        """
        return render(
            template,
            self.directory / f"{template}-{user}.json5",
            {
                "connect/endpoints": [self.endpoint],
                "transport/auth/usrpwd/user": user,
                "transport/auth/usrpwd/password": password or self.passwords[user],
            },
        )
