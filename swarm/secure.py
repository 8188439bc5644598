"""`--secure`: per-run credentials and the router's access-control list.

Every process logs in with its own identity (usrpwd): `supervisor`, `world`, `robot-<id>`,
`control` (the CLI, the view) and `monitor` (the launcher). The router denies by default;
anyone logged in may receive anything, but only the supervisor may publish S, robot i only
its own cmd, pose and state, and only the world sensors and truth. Robots are clients: peers
gossip and connect to each other directly, which would bypass the router's checks.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass
from pathlib import Path

RECEIVE = ["put", "delete", "query", "reply", "liveliness_token"]
DECLARE = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
CRED_ENV = "SWARM_CREDENTIALS"  # path of a "user:password" file a process logs in with


@dataclass(frozen=True)
class RunSecrets:
    dir: Path
    dictionary: Path  # the router's usrpwd dictionary file
    acl: Path  # JSON: {"access_control": {...}}
    users: dict[str, str]  # user -> password

    def credentials(self, user: str) -> Path:
        return self.dir / f"{user}.cred"


def _private_write(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)


def users_for(robots: list[int]) -> list[str]:
    return ["supervisor", "world", "control", "monitor", *(f"robot-{i}" for i in robots)]


def acl(prefix: str, robots: list[int]) -> dict:
    """The router's access_control section (Zenoh 1.x format)."""
    p = prefix
    # zenoh never lets a wildcard match a chunk starting with "@": the pose caches of
    # zenoh-ext (robot/i/pose/@adv/...) must be named for themselves
    cache = f"{p}/robot/*/pose/@adv/**"
    everything = [f"{p}/**", cache]
    rules = [
        # anyone logged in may listen and be delivered to
        {"id": "receive", "permission": "allow", "flows": ["egress"], "messages": RECEIVE,
         "key_exprs": everything},
        {"id": "listen", "permission": "allow", "flows": ["ingress"], "messages": DECLARE,
         "key_exprs": everything},
        # and be told who listens and answers: a zenoh client publisher sends only where
        # the router has told it a subscriber is (without this nothing a robot publishes
        # through a declared publisher ever leaves it)
        {"id": "be-told", "permission": "allow", "flows": ["egress"],
         "messages": [*DECLARE, "declare_queryable"], "key_exprs": everything},
        {"id": "ask-supervisor", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": [f"{p}/q/**", cache]},  # cache: a new follower
        {"id": "supervisor", "permission": "allow", "flows": ["ingress"],
         "messages": ["put", "declare_queryable", "reply", "liveliness_token"],
         "key_exprs": [f"{p}/formation", f"{p}/event", f"{p}/robot/*/control", f"{p}/q/**",
                       f"{p}/alive/supervisor/**"]},
        {"id": "world", "permission": "allow", "flows": ["ingress"],
         "messages": ["put", "liveliness_token"],
         "key_exprs": [f"{p}/robot/*/sensors", f"{p}/world/**", f"{p}/event",
                       f"{p}/alive/world/**"]},
    ]
    subjects = [{"id": u, "usernames": [u]} for u in ("supervisor", "world", "control", "monitor")]
    common = ["receive", "listen", "be-told", "ask-supervisor"]
    policies = [
        {"rules": [*common, "supervisor"], "subjects": ["supervisor"]},
        {"rules": [*common, "world"], "subjects": ["world"]},
        {"rules": common, "subjects": ["control", "monitor"]},
    ]
    for i in robots:
        rules.append({"id": f"robot-{i}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put", "liveliness_token"],
                      "key_exprs": [f"{p}/robot/{i}/cmd", f"{p}/robot/{i}/pose",
                                    f"{p}/robot/{i}/state", f"{p}/alive/robot/{i}"]})
        rules.append({"id": f"robot-{i}-cache", "permission": "allow", "flows": ["ingress"],
                      "messages": ["declare_queryable", "reply", "liveliness_token"],
                      # the cache's replies carry the pose key itself
                      "key_exprs": [f"{p}/robot/{i}/pose", f"{p}/robot/{i}/pose/@adv/**"]})
        subjects.append({"id": f"robot-{i}", "usernames": [f"robot-{i}"]})
        policies.append({"rules": ["receive", "listen", "be-told", "ask-supervisor", f"robot-{i}",
                                   f"robot-{i}-cache"],
                         "subjects": [f"robot-{i}"]})
    return {"access_control": {"enabled": True, "default_permission": "deny", "rules": rules,
                               "subjects": subjects, "policies": policies}}


def make_run_secrets(run_dir: str | Path, robots: list[int], prefix: str = "swarm") -> RunSecrets:
    """Fresh passwords for this run, written with owner-only permissions."""
    d = Path(run_dir)
    d.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(d, 0o700)
    users = {u: secrets.token_urlsafe(18) for u in users_for(robots)}
    dictionary = d / "users.txt"
    _private_write(dictionary, "".join(f"{u}:{pw}\n" for u, pw in users.items()))
    acl_path = d / "acl.json"
    _private_write(acl_path, json.dumps(acl(prefix, robots), indent=1))
    for u, pw in users.items():
        _private_write(d / f"{u}.cred", f"{u}:{pw}\n")
    return RunSecrets(d, dictionary, acl_path, users)


def acl_items(path: str | Path) -> dict:
    """A router's config items from an access-control file (JSON {"access_control": {...}});
    OSError, ValueError, KeyError or TypeError if it is not one."""
    return {f"access_control/{k}": v
            for k, v in json.loads(Path(path).read_text())["access_control"].items()}


def router_extra(s: RunSecrets) -> dict:
    """Config items for the router: the dictionary and the access-control list."""
    return {"transport/auth/usrpwd/dictionary_file": str(s.dictionary), **acl_items(s.acl)}


def read_credentials(path: str | Path) -> tuple[str, str]:
    text = Path(path).read_text().strip()
    user, sep, password = text.partition(":")
    if not sep or not user or not password:
        raise ValueError(f"{path}: expected one line user:password")
    return user, password
