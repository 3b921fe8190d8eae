"""Who may speak on the lab's own Zenoh router: credentials generated under the data dir, and the access
control that lets only the lab command a rig and only a rig speak for itself.

The router (the lab's embedded Zenoh session, ``make run``) authenticates every link by user name and password
(Zenoh's ``transport/auth/usrpwd``) against ``<data dir>/zenoh/credentials.txt``, one ``user:password`` per
line, readable by the lab's user only. ``lab`` is the lab's own user (its workers log in with it); every other
user is a rig, and its user name is its rig id: the access control below confines it to its own keys. A rig is
admitted with ``erlab rig add --id ID``, which writes its line and a file of its own to hand to the rig
(``<data dir>/zenoh/rigs/ID.credentials``). Zenoh reads both the dictionary and the access control when the
router opens (it cannot change them at run time): the lab admits a rig added while it runs at its next start.
"""

from __future__ import annotations

import logging
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from backend.rigs import protocol

log = logging.getLogger(__name__)

LAB_USER = "lab"
"""The lab's own user name on its router: the lab's session and its workers."""

SECRET_MODE = 0o600


@dataclass(frozen=True)
class Credential:
    """One user of the router."""

    user: str
    password: str = field(repr=False)

    def line(self) -> str:
        return f"{self.user}:{self.password}"


class CredentialError(ValueError):
    """A credentials file that cannot be used, with what is wrong with it."""


def zenoh_dir(data_dir: Path) -> Path:
    return data_dir / "zenoh"


def dictionary_path(data_dir: Path) -> Path:
    return zenoh_dir(data_dir) / "credentials.txt"


def rig_credentials_path(data_dir: Path, rig_id: str) -> Path:
    return zenoh_dir(data_dir) / "rigs" / f"{rig_id}.credentials"


def parse_line(line: str, where: str) -> Credential:
    user, sep, password = line.strip().partition(":")
    if not sep or not user or not password:
        raise CredentialError(
            f"{where}: expected 'user:password', found {len(line.strip())} characters without one"
        )
    return Credential(user, password)


def read_credentials(path: Path) -> Credential:
    """A rig's (or the lab's) credentials file: one ``user:password`` line."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise CredentialError(f"cannot read credentials {path}: {exc.strerror or exc}") from None
    lines = [line for line in text.splitlines() if line.strip()]
    if len(lines) != 1:
        raise CredentialError(f"{path}: expected one 'user:password' line, found {len(lines)}")
    return parse_line(lines[0], str(path))


def read_dictionary(path: Path) -> dict[str, str]:
    users: dict[str, str] = {}
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            credential = parse_line(line, f"{path} line {number}")
            users[credential.user] = credential.password
    return users


def _write_secret(path: Path, text: str) -> None:
    """Write a file only its owner can read, replacing any older one in one step (never half-written)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    os.chmod(path.parent, 0o700)
    temporary = path.with_name(f".{path.name}.{secrets.token_hex(4)}")
    fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, SECRET_MODE)
    try:
        with os.fdopen(fd, "w") as out:
            out.write(text)
            out.flush()
            os.fsync(out.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def _keep_private(path: Path) -> None:
    """A secret file someone else may read is made private again (and said so)."""
    mode = path.stat().st_mode & 0o777
    if mode & 0o077:
        os.chmod(path, SECRET_MODE)
        log.warning("%s was readable by others (mode %o): now %o", path, mode, SECRET_MODE)


def ensure_dictionary(data_dir: Path) -> dict[str, str]:
    """The router's users, the lab's own created on first start."""
    path = dictionary_path(data_dir)
    if not path.exists():
        _write_secret(path, Credential(LAB_USER, secrets.token_urlsafe(24)).line() + "\n")
        log.info("generated the lab's Zenoh credentials in %s", path)
    _keep_private(path)
    users = read_dictionary(path)
    if LAB_USER not in users:
        users[LAB_USER] = secrets.token_urlsafe(24)
        _write_secret(path, "".join(f"{u}:{p}\n" for u, p in users.items()))
    return users


def lab_credential(data_dir: Path) -> Credential:
    return Credential(LAB_USER, ensure_dictionary(data_dir)[LAB_USER])


def add_rig(data_dir: Path, rig_id: str) -> tuple[Credential, bool]:
    """Admit a rig: its line in the dictionary (a new password unless it has one) and its own credentials
    file. Returns the credential and whether it is new."""
    if not protocol.valid_id(rig_id):
        raise CredentialError(f"{rig_id!r}: a rig id is 1-64 ASCII letters, digits, '-' or '_'")
    if rig_id == LAB_USER:
        raise CredentialError(f"{rig_id!r} is the lab's own user name, not a rig's")
    users = ensure_dictionary(data_dir)
    created = rig_id not in users
    if created:
        users[rig_id] = secrets.token_urlsafe(24)
        _write_secret(dictionary_path(data_dir), "".join(f"{u}:{p}\n" for u, p in users.items()))
    credential = Credential(rig_id, users[rig_id])
    _write_secret(rig_credentials_path(data_dir, rig_id), credential.line() + "\n")
    return credential, created


def admitted_rigs(users: dict[str, str]) -> list[str]:
    return sorted(u for u in users if u != LAB_USER and protocol.valid_id(u))


def access_control(rig_ids: list[str], prefix: str) -> dict[str, Any]:
    """Zenoh's access control for the lab's router: deny by default; the lab may send actions to every rig and
    ask its info and control, and hears everything under the prefix; a rig may publish (state, camera), declare
    its liveliness and queryables and reply only under its own key, and receives only its own key's traffic.
    The rules of deploy/zenoh-router.json5 (docker-compose.yml), made for the admitted rigs."""
    rules: list[dict[str, Any]] = [
        # the lab (and its workers) listens to everything under the prefix ...
        {
            "id": "lab-listens",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
            "key_exprs": [f"{prefix}/**"],
        },
        # ... sends a rig actions and asks it its info and commands: nothing else, so its login cannot pose
        # as a rig either
        {
            "id": "lab-acts",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["put"],
            "key_exprs": [f"{prefix}/*/action"],
        },
        {
            "id": "lab-asks",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["query"],
            "key_exprs": [f"{prefix}/*/control", f"{prefix}/*/info"],
        },
        {
            "id": "lab-receives",
            "permission": "allow",
            "flows": ["egress"],
            # the rigs' subscriber declarations too: without them a client's action publisher sees no
            # matching subscriber and drops its puts
            "messages": ["put", "reply", "liveliness_token", "declare_subscriber", "declare_queryable"],
            "key_exprs": [f"{prefix}/**"],
        },
    ]
    subjects: list[dict[str, Any]] = [{"id": LAB_USER, "usernames": [LAB_USER]}]
    policies: list[dict[str, Any]] = [
        {"rules": ["lab-listens", "lab-acts", "lab-asks", "lab-receives"], "subjects": [LAB_USER]}
    ]
    for rig_id in rig_ids:
        own = [f"{prefix}/{rig_id}/**"]
        rules += [
            {
                "id": f"rig-{rig_id}-sends",
                "permission": "allow",
                "flows": ["ingress"],
                "messages": ["put", "declare_subscriber", "declare_queryable", "reply", "liveliness_token"],
                "key_exprs": own,
            },
            {
                "id": f"rig-{rig_id}-receives",
                "permission": "allow",
                "flows": ["egress"],
                "messages": ["put", "query", "declare_subscriber"],
                "key_exprs": own,
            },
        ]
        subjects.append({"id": f"rig-{rig_id}", "usernames": [rig_id]})
        policies.append(
            {"rules": [f"rig-{rig_id}-sends", f"rig-{rig_id}-receives"], "subjects": [f"rig-{rig_id}"]}
        )
    if rig_ids:
        # the lab's directory watches every rig's state with one wildcard subscriber; a client publishes only
        # while it knows of a subscriber its rules let it see (the rules match by inclusion, and
        # <prefix>/*/state is not under <prefix>/<id>/**): without this, a rig restarted while no session
        # runs on it would never be heard by the lab
        rules.append(
            {
                "id": "rigs-see-the-lab-watching",
                "permission": "allow",
                "flows": ["egress"],
                "messages": ["declare_subscriber"],
                "key_exprs": [f"{prefix}/*/state"],
            }
        )
        policies.append({"rules": ["rigs-see-the-lab-watching"], "subjects": [f"rig-{r}" for r in rig_ids]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


@dataclass(frozen=True)
class RouterGuard:
    """What the lab's router opens with: its users' dictionary, its access control, the lab's own login."""

    dictionary: Path
    access_control: dict[str, Any]
    lab: Credential
    rigs: list[str]


def router_guard(data_dir: Path, prefix: str) -> RouterGuard:
    """The guard for the lab's router: the dictionary created on first start, the admitted rigs' rules."""
    users = ensure_dictionary(data_dir)
    rigs = admitted_rigs(users)
    return RouterGuard(
        dictionary=dictionary_path(data_dir),
        access_control=access_control(rigs, prefix),
        lab=Credential(LAB_USER, users[LAB_USER]),
        rigs=rigs,
    )
