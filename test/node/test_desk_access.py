"""The control desk's access rules on a real desk process (issue 14): off loopback it refuses to
start without a token, and with one every route but the static files wants it."""
import os
import re
import time
import urllib.error
import urllib.request

from support.isolation import node_echo

from hyd_msgs_util.launcher import ProcessGroup, param_args

TOKEN = "s3cret-token-of-the-lab"


def _get(url: str, headers=None) -> tuple[int, str, dict]:
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=5) as r:
            return r.status, r.read().decode(errors="replace"), dict(r.headers)
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read().decode(errors="replace"), dict(exc.headers)


def test_off_loopback_without_a_token_the_desk_refuses_to_start():
    with ProcessGroup(env=dict(os.environ), echo=node_echo()) as group:
        desk = group.start("hyd_io_bridge", "control_desk",
                           param_args({"desk.host": "0.0.0.0", "desk.port": 0}))
        assert desk.wait(30) == 2, desk.output()[-2000:]
        assert "desk.token" in desk.output() and "network" in desk.output()


def test_with_a_token_every_route_but_the_static_files_wants_it():
    with ProcessGroup(env=dict(os.environ), echo=node_echo()) as group:
        desk = group.start("hyd_io_bridge", "control_desk",
                           param_args({"desk.host": "0.0.0.0", "desk.port": 0,
                                       "desk.token": TOKEN}))
        end, port = time.monotonic() + 30, None
        while port is None and time.monotonic() < end:
            m = re.search(r"control desk on http://0\.0\.0\.0:(\d+)/\?token=<desk\.token>",
                          desk.output())
            port = int(m.group(1)) if m else None
            time.sleep(0.1)
        assert port, desk.output()[-2000:]
        base = f"http://127.0.0.1:{port}"
        assert TOKEN not in desk.output()                   # the log names it, never shows it
        for path in ("/", "/window.csv", "/ws"):
            code, body, _ = _get(base + path)
            assert code == 403 and "token" in body, (path, code)
            code, _, _ = _get(base + path + "?token=wrong-" + TOKEN)
            assert code == 403, path
        code, body, headers = _get(f"{base}/?token={TOKEN}")
        assert code == 200 and "control desk" in body
        cookie = headers.get("Set-Cookie", "").split(";")[0]
        assert cookie.startswith("hyd_desk_token=") and "HttpOnly" in headers.get("Set-Cookie", "")
        code, body, _ = _get(base + "/window.csv", {"Cookie": cookie})
        assert code == 200 and body.startswith("stamp_ns,t_s,x_m")
        assert _get(base + "/static/desk.js")[0] == 200     # the script is no secret
