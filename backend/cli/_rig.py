"""``erlab rig serve``: an emulated rig — a simulator run as if it were hardware, reached over Zenoh."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from backend.cli._common import SubParsers, UsageError, known_plant

if TYPE_CHECKING:
    from backend.zenoh_auth import Credential
    from backend.zenoh_peer import ZenohPeer

RIG_RECONNECT_MS = 50
"""A rig tries a lost link again every 50 ms (docs/rig-protocol.md): a stop re-sent by the lab reaches it soon
after the link heals."""


def register(sub: SubParsers) -> None:
    rig = sub.add_parser("rig", help="run, check or admit a rig over Zenoh", description=__doc__)
    rsub = rig.add_subparsers(dest="rig_command", metavar="COMMAND", required=True)
    serve = rsub.add_parser(
        "serve",
        help="serve an emulated rig",
        description="Run a simulated plant as a real-time rig over Zenoh.",
    )
    serve.add_argument("--plant", required=True, help="a registered plant (see `erlab plants`)")
    serve.add_argument("--id", required=True, help="rig id (letters, digits, '-', '_')")
    serve.add_argument("--noise", type=float, default=0.0, help="sensor noise std (observation units)")
    serve.add_argument("--friction", type=float, default=0.0, help="Coulomb friction torque, Nm")
    serve.add_argument("--stiction", type=float, default=0.0, help="static friction torque, Nm")
    serve.add_argument("--delay", type=int, default=0, help="actuation delay, whole samples")
    serve.add_argument(
        "--watchdog", type=int, default=10, help="samples without an action before the rig goes safe"
    )
    serve.add_argument(
        "--connect", action="append", default=[], help="Zenoh endpoint to connect to (repeatable)"
    )
    serve.add_argument(
        "--listen", action="append", default=[], help="Zenoh endpoint to listen on (repeatable)"
    )
    serve.add_argument(
        "--mode",
        choices=["peer", "client"],
        default="client",
        help="Zenoh mode: client (default: one authenticated link to the router) or peer (a peer also "
        "listens and links to other peers, and those links carry no login: only without authentication)",
    )
    add_login_arguments(serve, "the rig's")
    serve.add_argument("--prefix", default="erlab/rigs", help="key-expression prefix")
    serve.add_argument(
        "--no-teleport",
        action="store_true",
        help="behave as a physical rig: refuse to be placed at a state (the lab drives it to each start)",
    )
    serve.add_argument(
        "--protocol", type=int, choices=[1, 2, 3], default=3, help="protocol version to speak (default 3)"
    )
    serve.add_argument(
        "--record",
        metavar="FILE.npz",
        help="on exit, write every published state and the action applied before it (for verification)",
    )
    serve.add_argument("--seed", type=int, default=0)
    serve.add_argument(
        "--priority",
        type=int,
        default=50,
        help="SCHED_FIFO priority of the rig's threads, 1-99 (0: normal scheduling; needs root or CAP_SYS_NICE)",
    )
    serve.set_defaults(handler=run_serve)
    check = rsub.add_parser(
        "check",
        help="check a live rig against the protocol's obligations",
        description="Run the protocol's obligations (docs/rig-protocol.md) against a live rig and print a "
        "pass/fail table; exit 1 if any fails. It drives the rig (actions up to its limits, the watchdog, the "
        "stop latch): use a rig no session uses.",
    )
    check.add_argument("--id", required=True, help="rig id")
    check.add_argument(
        "--connect",
        action="append",
        default=[],
        help="Zenoh endpoint to connect to (repeatable; default the lab's tcp/127.0.0.1:7447)",
    )
    check.add_argument("--mode", choices=["peer", "client"], default="client")
    add_login_arguments(check, "the lab's")
    check.add_argument("--prefix", default="erlab/rigs")
    check.set_defaults(handler=run_check)
    add = rsub.add_parser(
        "add",
        help="admit a rig to the lab's Zenoh router",
        description="Admit a rig to the lab's own Zenoh router: a user named by its id, with a new password, in "
        "<data dir>/zenoh/credentials.txt, and the rig's own credentials file (user:password, mode 0600) to "
        "copy to the rig. The router reads its users when the lab starts: restart a running lab.",
    )
    add.add_argument("--id", required=True, help="rig id (letters, digits, '-', '_')")
    add.add_argument("--data-dir", type=Path, help="the lab's data directory (ERLAB_DATA_DIR, default ./var)")
    add.set_defaults(handler=run_add)


def add_login_arguments(p: argparse.ArgumentParser, whose: str) -> None:
    p.add_argument(
        "--credentials",
        type=Path,
        metavar="FILE",
        help=f"{whose} Zenoh login, a file of one user:password line (default: from the lab's data directory "
        "on this host, if there; else --user)",
    )
    p.add_argument(
        "--user",
        default=os.environ.get("ERLAB_ZENOH_USER"),
        help="user name for a router that authenticates; the password comes from ERLAB_ZENOH_PASSWORD",
    )
    p.add_argument("--data-dir", type=Path, help="the lab's data directory (ERLAB_DATA_DIR, default ./var)")


def login(args: argparse.Namespace, on_this_host: Callable[[Path], Credential | None]) -> Credential | None:
    """The login the command uses: --credentials, else --user with ERLAB_ZENOH_PASSWORD (not an option: argv
    is visible to every user), else what the lab's data directory on this host holds for it, else none."""
    from backend.zenoh_auth import Credential, CredentialError, read_credentials

    try:
        if args.credentials is not None:
            return read_credentials(args.credentials)
        if args.user:
            password = os.environ.get("ERLAB_ZENOH_PASSWORD")
            if not password:
                raise UsageError(f"--user {args.user}: set its password in ERLAB_ZENOH_PASSWORD")
            return Credential(args.user, password)
        return on_this_host(data_dir(args))
    except CredentialError as exc:
        raise UsageError(str(exc)) from None


def data_dir(args: argparse.Namespace) -> Path:
    from backend.config import Settings

    return args.data_dir if args.data_dir is not None else Settings().data_dir


def refused(peer: ZenohPeer, credential: Credential | None) -> UsageError:
    why = peer.error or "could not open a Zenoh session"
    hint = (
        " (no login given: a router that authenticates refuses the link; admit the rig with `erlab rig add "
        "--id ID` on the lab's host and pass its file with --credentials)"
        if credential is None
        else f" (logged in as {credential.user!r}: is the lab running and reachable there? if it is, check the "
        "password, and that the lab was restarted since the rig was added)"
    )
    return UsageError(why + hint)


def run_add(args: argparse.Namespace) -> int:
    from backend.zenoh_auth import CredentialError, add_rig, rig_credentials_path

    directory = data_dir(args)
    try:
        credential, created = add_rig(directory, args.id)
    except (CredentialError, OSError) as exc:
        raise UsageError(str(exc)) from None
    path = rig_credentials_path(directory, args.id)
    print(
        f"rig {args.id}: {'admitted' if created else 'already admitted'}; its login is in {path} (mode 0600)"
    )
    print("copy that file to the rig, readable only by the rig's user, and start it with")
    print(f"  erlab rig serve --id {args.id} --plant NAME --connect tcp/LAB-HOST:7447 --credentials FILE")
    print(
        f"(a rig of its own: Zenoh client mode, transport/auth/usrpwd user {credential.user!r} and the password "
        "in the file; docs/rig-protocol.md). The lab admits it at its next start: restart a running lab."
    )
    return 0


def run_serve(args: argparse.Namespace) -> int:
    known_plant(args.plant)  # any registered plant, a plug-in's or a plant file's too
    import plants
    from backend.rigs.emulated import EmulatedRig
    from backend.zenoh_peer import ZenohPeer

    try:
        realism = plants.Realism(
            sensor_noise=args.noise, coulomb_friction=args.friction, stiction=args.stiction, delay=args.delay
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.watchdog < 1:
        raise UsageError("--watchdog must be ≥ 1 sample")
    from backend.rigs import protocol

    if not protocol.valid_id(args.id):
        raise UsageError(f"--id {args.id!r}: a rig id is 1-64 ASCII letters, digits, '-' or '_'")
    from backend.zenoh_auth import read_credentials, rig_credentials_path

    def rig_file(directory: Path) -> Credential | None:
        path = rig_credentials_path(directory, args.id)
        return read_credentials(path) if path.is_file() else None

    credential = login(args, rig_file)
    if credential is not None and credential.user != args.id:
        raise UsageError(
            f"the login is {credential.user!r}, the rig {args.id!r}: a rig logs in under its own id "
            "(the router lets a user speak only for the rig of that name)"
        )
    peer = ZenohPeer(
        connect=args.connect,
        listen=args.listen,
        mode=args.mode,
        user=credential.user if credential else None,
        password=credential.password if credential else None,
        reconnect_ms=RIG_RECONNECT_MS,
    )
    peer.open()
    if peer.session is None:
        raise refused(peer, credential)
    try:
        rig = EmulatedRig(
            peer.session,
            plant=args.plant,
            rig_id=args.id,
            realism=realism,
            watchdog=args.watchdog,
            prefix=args.prefix,
            seed=args.seed,
            can_teleport=not args.no_teleport,
            protocol=args.protocol,
            record=args.record is not None,
        )
    except ValueError as exc:
        peer.close()
        raise UsageError(str(exc)) from None
    signal.signal(signal.SIGTERM, lambda *_: rig.stop())
    from backend.rigs.realtime import RealtimeScheduling

    try:
        realtime = RealtimeScheduling(args.priority)
    except ValueError as exc:
        rig.close()
        peer.close()
        raise UsageError(str(exc)) from None
    # after the Zenoh session is open: its threads deliver the actions and must be real-time too
    scheduled = realtime.enter()
    print(
        f"rig {args.id}: {args.plant} at {1 / rig.spec.ts:g} Hz under {rig.keys['state'].rsplit('/', 1)[0]}"
        + (f", SCHED_FIFO {args.priority}" if scheduled else ", normal scheduling"),
        flush=True,
    )
    try:
        rig.run()
    except KeyboardInterrupt:
        pass
    finally:
        rig.close()
        peer.close()
        if args.record:
            from backend.rigs.emulated import save_record

            save_record(rig, args.record)
    print(
        f"rig {args.id}: stopped (missed deadlines {rig.missed}, malformed messages {rig.malformed},"
        f" overruns {rig.overruns} stalling {1000 * rig.stalled_seconds:.0f} ms)",
        file=sys.stderr,
    )
    return 0


def run_check(args: argparse.Namespace) -> int:
    from backend.rigs import protocol
    from backend.rigs.conformance import format_table
    from backend.rigs.conformance import run_check as check_rig
    from backend.zenoh_peer import ZenohPeer

    if not protocol.valid_id(args.id):
        raise UsageError(f"--id {args.id!r}: a rig id is 1-64 ASCII letters, digits, '-' or '_'")
    from backend.rigs.conformance import check_login
    from backend.zenoh_auth import LAB_USER, Credential, dictionary_path, read_dictionary

    def lab_login(directory: Path) -> Credential | None:
        # on the lab's host: the lab's own line of its router's dictionary
        path = dictionary_path(directory)
        if not path.is_file():
            return None
        users = read_dictionary(path)
        return Credential(LAB_USER, users[LAB_USER]) if LAB_USER in users else None

    credential = login(args, lab_login)
    endpoints = args.connect or ["tcp/127.0.0.1:7447"]
    peer = ZenohPeer(
        connect=endpoints,
        mode=args.mode,
        user=credential.user if credential else None,
        password=credential.password if credential else None,
    )
    peer.open()
    if peer.session is None:
        raise refused(peer, credential)
    try:
        results = check_rig(peer.session, args.id, args.prefix)
    finally:
        peer.close()
    results.append(check_login(endpoints, args.id, args.prefix))
    print(f"rig {args.id}: protocol conformance")
    print(format_table(results))
    return 0 if results and all(r.passed for r in results) else 1
