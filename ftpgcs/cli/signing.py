"""`ftpgcs setup-signing`: install a MAVLink 2 signing key on a vehicle and confirm it."""

from __future__ import annotations

import argparse
import sys

from ftpgcs.errors import InputError


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    ss = sub.add_parser(
        "setup-signing",
        help="install a MAVLink 2 signing key on a vehicle (SETUP_SIGNING) and confirm it",
    )
    ss.add_argument("--to", required=True, metavar="URL", help="link URL of the vehicle")
    ss.add_argument(
        "--signing-key", required=True, metavar="FILE", help="the key: 64 hex digits, mode 600"
    )
    ss.add_argument(
        "--sysid", type=int, help="the vehicle's system id (default: the one heard on the link)"
    )
    ss.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="how long to wait for the vehicle's HEARTBEAT (default 10 s)",
    )
    ss.set_defaults(func=run_setup_signing)


def run_setup_signing(args: argparse.Namespace) -> int:
    from ftpgcs.link.connection import Connection, LinkUrl, wait_for_vehicle
    from ftpgcs.link.signing import install_key, load_signing_key

    key = load_signing_key(args.signing_key)
    url = LinkUrl.parse(args.to)
    if args.sysid is not None and not 1 <= args.sysid <= 255:
        raise InputError(f"--sysid {args.sysid}: must be in 1..255")
    # Unsigned messages are heard until the key is confirmed: the vehicle may not have it yet.
    with Connection(url, signing=key, accept_unsigned=True) as connection:
        sysid = wait_for_vehicle(connection, args.sysid, args.connect_timeout)
        result = install_key(connection, sysid, key)
    print(
        f"vehicle sysid {sysid} on {url}: signing key {key.fingerprint} installed and in use "
        f"(a signed request answered with messages signed by it, {result.confirmed_after_s:.1f} s "
        "after SETUP_SIGNING)"
    )
    if result.unsigned_refused:
        print(f"{url} now ignores unsigned messages")
    elif result.unsigned_refused is False:
        print(
            f"ftpgcs: warning: {url} still accepts unsigned messages (ArduPilot does on SERIAL0, "
            "its USB port): signing is enforced on its other ports",
            file=sys.stderr,
        )
    return 0
