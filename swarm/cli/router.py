"""`swarm router`: the swarm's Zenoh router on its own, for a swarm spread over hosts.

The same router `swarm up` starts (it runs this command as its child): embedded in Python
(no zenohd), no multicast scouting, a 1 s lease. It prints where it listens, then each swarm
process that joins or leaves, as the liveliness tokens of the swarm's roles (world,
supervisor, robot i) appear and vanish. Ctrl-C or SIGTERM ends it; exit 2 when an endpoint
is malformed or cannot be bound (in use, or no such address here), naming it.

`--secure-dir DIR` locks the bus down as `swarm up --secure` does: the router takes only the
logins of DIR/users.txt and applies DIR/acl.json. If DIR has no such files, they are made
(with one credentials file per process, owner-only) for the robots of `--ids`.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from swarm.bus import BusError, run_router, session_extra
from swarm.errors import InputError
from swarm.ids import parse_ids
from swarm.topics import Topics


def secure_items(d: Path, ids: list[int] | None, prefix: str) -> dict[str, Any]:
    """The router's config items for the credentials in `d`, made first if `d` has none."""
    from swarm import secure

    dictionary, acl = d / "users.txt", d / "acl.json"
    if not dictionary.exists() and not acl.exists():
        if not ids:
            raise InputError(f"--secure-dir: {d} holds no users.txt and acl.json; give "
                             "--ids (the robots of the run) to make them")
        secure.make_run_secrets(d, ids, prefix)
        print(f"swarm router: made credentials in {d}: copy world.cred and supervisor.cred "
              "to the world's host, robot-I.cred to robot I's host, control.cred to whoever "
              "runs swarm status/kill/view; each process reads its file from "
              f"${secure.CRED_ENV}", file=sys.stderr, flush=True)
    try:
        items = secure.acl_items(acl)
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise InputError(f"--secure-dir: {acl} is not an access-control file ({e})") from None
    if not dictionary.is_file():
        raise InputError(f"--secure-dir: {dictionary} is missing")
    return {"transport/auth/usrpwd/dictionary_file": str(dictionary), **items}


class Presence:
    """One line per swarm process joining or leaving, from its liveliness token."""

    def __init__(self, topics: Topics):
        self.topics = topics
        self.t0 = time.monotonic()

    def __call__(self, key: str, alive: bool) -> None:
        rest = key[len(self.topics.prefix) + len("/alive/"):].split("/")
        who = f"robot {rest[1]}" if rest[0] == "robot" and len(rest) > 1 else rest[0]
        print(f"swarm router: {time.monotonic() - self.t0:8.1f} s  {who} "
              f"{'joined' if alive else 'left'}", file=sys.stderr, flush=True)


def main(args) -> int:
    endpoints = args.listen or ["tcp/127.0.0.1:7447"]
    extra = session_extra(args.clock or "lockstep")
    if args.secure_dir:
        ids = parse_ids(args.ids) if args.ids else None
        extra.update(secure_items(Path(args.secure_dir), ids, args.prefix))
    topics = Topics(args.prefix)

    def ready(eps: list[str]) -> None:
        # on stdout: `swarm up` waits for this line
        print(f"router listening on {' '.join(eps)}"
              f"{' (secure: ' + args.secure_dir + ')' if args.secure_dir else ''}", flush=True)

    watch = None if args.quiet else (topics.alive_all, Presence(topics))
    try:
        run_router(endpoints, lease_ms=args.lease_ms, ready=ready, extra=extra or None,
                   watch=watch, connect=args.connect or ())
    except BusError as e:
        print(f"swarm router: {e}", file=sys.stderr)
        return 2
    return 0
