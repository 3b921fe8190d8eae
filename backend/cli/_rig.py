"""``erlab rig serve``: an emulated rig — a simulator run as if it were hardware, reached over Zenoh."""

from __future__ import annotations

import argparse
import os
import signal
import sys

from backend.cli._common import PLANT_NAMES, SubParsers, UsageError

RIG_RECONNECT_MS = 50
"""A rig tries a lost link again every 50 ms (docs/rig-protocol.md): a stop re-sent by the lab reaches it soon
after the link heals."""


def register(sub: SubParsers) -> None:
    rig = sub.add_parser("rig", help="run an emulated rig over Zenoh", description=__doc__)
    rsub = rig.add_subparsers(dest="rig_command", metavar="COMMAND", required=True)
    serve = rsub.add_parser(
        "serve",
        help="serve an emulated rig",
        description="Run a simulated plant as a real-time rig over Zenoh.",
    )
    serve.add_argument("--plant", required=True, choices=PLANT_NAMES)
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
        default="peer",
        help="Zenoh mode: peer (default, the lab's embedded router) or client (of a deployment's router)",
    )
    serve.add_argument(
        "--user",
        default=os.environ.get("ERLAB_ZENOH_USER"),
        help="user name for a router that authenticates; the password comes from ERLAB_ZENOH_PASSWORD",
    )
    serve.add_argument("--prefix", default="erlab/rigs", help="key-expression prefix")
    serve.add_argument(
        "--no-teleport",
        action="store_true",
        help="behave as a physical rig: refuse to be placed at a state (the lab drives it to each start)",
    )
    serve.add_argument(
        "--protocol", type=int, choices=[1, 2], default=2, help="protocol version to speak (default 2)"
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
    check.add_argument("--mode", choices=["peer", "client"], default="peer")
    check.add_argument("--user", default=os.environ.get("ERLAB_ZENOH_USER"))
    check.add_argument("--prefix", default="erlab/rigs")
    check.set_defaults(handler=run_check)


def run_serve(args: argparse.Namespace) -> int:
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
    password = os.environ.get("ERLAB_ZENOH_PASSWORD")  # not an option: argv is visible to every user
    if args.user and not password:
        raise UsageError(f"--user {args.user}: set its password in ERLAB_ZENOH_PASSWORD")
    peer = ZenohPeer(
        connect=args.connect,
        listen=args.listen,
        mode=args.mode,
        user=args.user,
        password=password,
        reconnect_ms=RIG_RECONNECT_MS,
    )
    peer.open()
    if peer.session is None:
        raise UsageError(peer.error or "could not open a Zenoh session")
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
    peer = ZenohPeer(
        connect=args.connect or ["tcp/127.0.0.1:7447"],
        mode=args.mode,
        user=args.user,
        password=os.environ.get("ERLAB_ZENOH_PASSWORD"),
    )
    peer.open()
    if peer.session is None:
        raise UsageError(peer.error or "could not open a Zenoh session")
    try:
        results = check_rig(peer.session, args.id, args.prefix)
    finally:
        peer.close()
    print(f"rig {args.id}: protocol conformance")
    print(format_table(results))
    return 0 if results and all(r.passed for r in results) else 1
