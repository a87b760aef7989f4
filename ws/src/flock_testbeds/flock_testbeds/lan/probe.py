"""A UDP loss probe between two LAN hosts (no ping needed): an echo side and a sending side.

``python -m flock_testbeds.lan.probe echo --port 9000 --seconds 10`` prints {"received": n} when done;
``python -m flock_testbeds.lan.probe send HOST --port 9000 --count 200 --interval 0.01`` prints
{"sent": 200, "echoed": m}: the round trip (the echo side's count is the one-way figure).
"""
from __future__ import annotations

import argparse
import json
import socket
import sys
import time


def echo(port: int, seconds: float) -> dict[str, int]:
    """Echo every datagram arriving on ``port`` for ``seconds`` (or until a "stop" datagram); count them."""
    received = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("0.0.0.0", port))
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            sock.settimeout(left)
            try:
                data, peer = sock.recvfrom(256)
            except socket.timeout:
                break
            if data == b"stop":
                break
            received += 1
            sock.sendto(data, peer)
    return {"received": received}


def send(host: str, port: int, count: int, interval: float, linger: float = 1.0) -> dict[str, int]:
    """Send ``count`` numbered datagrams every ``interval`` s and count the distinct ones echoed back."""
    echoed: set[int] = set()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setblocking(False)

        def drain() -> None:
            while True:
                try:
                    data = sock.recv(256)
                except (BlockingIOError, ConnectionRefusedError):
                    return
                if data.isdigit():
                    echoed.add(int(data))

        for k in range(count):
            try:
                sock.sendto(str(k).encode(), (host, port))
            except OSError:
                pass  # a dropped datagram (iptables DROP on OUTPUT answers EPERM): counted as lost
            drain()
            time.sleep(interval)
        deadline = time.monotonic() + linger
        while time.monotonic() < deadline:
            drain()
            time.sleep(0.01)
        for _ in range(20):  # ask the echo side to stop (the link may drop some of these)
            try:
                sock.sendto(b"stop", (host, port))
            except OSError:
                pass
            time.sleep(0.005)
    return {"sent": count, "echoed": len(echoed)}


def main(argv: list[str] | None = None) -> int:
    """Run ``echo`` or ``send`` and print its counts as one JSON line."""
    parser = argparse.ArgumentParser(prog="python -m flock_testbeds.lan.probe", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="side", required=True)
    side_echo = sub.add_parser("echo")
    side_echo.add_argument("--port", type=int, default=9000)
    side_echo.add_argument("--seconds", type=float, default=10.0)
    side_send = sub.add_parser("send")
    side_send.add_argument("host")
    side_send.add_argument("--port", type=int, default=9000)
    side_send.add_argument("--count", type=int, default=200)
    side_send.add_argument("--interval", type=float, default=0.01)
    args = parser.parse_args(argv)
    if args.side == "echo":
        result = echo(args.port, args.seconds)
    else:
        result = send(args.host, args.port, args.count, args.interval)
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
