"""Where the console listens: is an address loopback-only, and the next free port.

    is_loopback(host) -> bool        only this machine can reach ``host``
    pick_port(host, port) -> int     ``port`` if free, else the next free one (printed)

``panels.server.serve`` warns when it binds an address others can reach (anyone there could
move the arm) and moves to the next free port when the asked one is busy.
"""
from __future__ import annotations

import ipaddress
import socket


def is_loopback(host: str) -> bool:
    """Whether ``host`` is reachable from this machine only (``localhost``, 127.0.0.0/8, ::1)."""
    if host in ("localhost",):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def port_free(host: str, port: int) -> bool:
    """Whether a TCP socket can bind ``host:port`` now."""
    fam = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(fam, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def pick_port(host: str, port: int, tries: int = 20) -> int:
    """``port`` if free, else the next free one (printed); raises OSError if none."""
    if port == 0:
        return 0
    for p in range(port, min(port + tries, 65536)):
        if port_free(host, p):
            if p != port:
                print(f"tactile-console: port {port} is busy; using the next free port {p}", flush=True)
            return p
    raise OSError(f"ports {port}-{port + tries - 1} on {host} are all busy; choose another with --port")
