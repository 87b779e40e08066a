"""Who may use the desk: the address it binds and the token a page must present. No rclpy import.

On 127.0.0.1 (the default) only the rig PC's own user reaches it. Any other address makes the desk
reachable from the network, and the page that drives 157 kN must then prove it was handed the
token: the desk refuses to start on such an address without one.
"""
from __future__ import annotations

import hmac
import ipaddress

LOOPBACK = "127.0.0.1"
TOKEN_MIN_LENGTH = 16


def is_loopback(host: str) -> bool:
    """Whether `host` (an IP address or 'localhost') is reachable only from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def bind_problem(host: str, token: str) -> str:
    """'' if the desk may bind `host` with `token`, else why not."""
    if not host:
        return "desk.host is empty"
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if host != "localhost":
            return f"desk.host must be an IP address (got {host!r})"
    if is_loopback(host):
        return ""
    if len(token) < TOKEN_MIN_LENGTH:
        return (f"desk.host {host} is reachable from the network: set desk.token to a secret of "
                f"at least {TOKEN_MIN_LENGTH} characters, which every page must present")
    return ""


def token_required(host: str) -> bool:
    return not is_loopback(host)


def token_ok(given: str, expected: str) -> bool:
    """Constant-time comparison: the time taken tells nothing about the token."""
    return hmac.compare_digest(given.encode(), expected.encode())
