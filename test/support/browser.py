"""Headless Chromium driven by selenium, for the control desk's tests and benchmark.

Debian's chromium and chromium-driver (/usr/bin/chromium, /usr/bin/chromedriver; test/setup_env.sh
installs them where apt-get can). Started as the workplace's probe did: headless, no sandbox (root),
no GPU, and without background networking (this machine's closed network refuses it, many
connections at a time), each browser with an empty profile of its own.

And without the right to raise its own priority, as an operator's browser runs on a rig PC (a
user's process): Chromium sets its browser and I/O threads to nice -8 where it may -- as root here
it may, and then its main thread (~30 % of a core drawing the desk) outweighed the reference node
(nice -10, the test process at 0) and the rig's nodes lost periods (a 5 mm step tracked to 1.1 mm,
jogs that did not move). The driver starts under `setpriv` with CAP_SYS_NICE out of its bounding
set, so neither it nor any browser process it starts can raise a priority. Headless, Chromium
also starts a page's renderer at nice 5, as for a tab in the background, and keeps it there
(measured: the renderer, the page's timers and the jog's repeats in it, at nice 5 while drawing
the desk at ~30 % of a core; a shown tab's renderer runs at 0). Once the page is loaded every
browser thread is set to nice 0 (`at_normal_priority`): a user's foreground browser.
"""
from __future__ import annotations

import os
import shutil
import signal
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
SETPRIV = "/usr/bin/setpriv"    # util-linux
FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
         "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--window-size=1600,1000",
         # a page in the background must keep its timers (the jog's repeats) as a shown one
         "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
         "--disable-backgrounding-occluded-windows")


def missing() -> str:
    """'' if the browser and its driver are installed, else what is missing and how to get it."""
    gone = [p for p in (CHROMIUM, CHROMEDRIVER, SETPRIV) if not Path(p).exists()]
    return ("" if not gone else
            f"{', '.join(gone)} missing: apt-get install -y chromium chromium-driver util-linux "
            "(test/setup_env.sh does it where it can)")


_DRIVER: Optional[str] = None


def _unprivileged_driver() -> str:
    """A wrapper that starts chromedriver without CAP_SYS_NICE (bounding set: its children cannot
    get it back), written once per test process."""
    global _DRIVER
    if _DRIVER is None:
        path = Path(tempfile.mkdtemp(prefix="hyd-desk-driver-")) / "chromedriver"
        path.write_text("#!/bin/sh\n"
                        f"exec {SETPRIV} --inh-caps=-sys_nice --bounding-set=-sys_nice -- "
                        f'{CHROMEDRIVER} "$@"\n')
        path.chmod(0o755)
        _DRIVER = str(path)
    return _DRIVER


class Browser:
    """One headless Chromium with the desk page open."""

    def __init__(self, url: str):
        self.profile = tempfile.mkdtemp(prefix="hyd-desk-chromium-")
        opts = webdriver.ChromeOptions()
        opts.binary_location = CHROMIUM
        for f in FLAGS:
            opts.add_argument(f)
        opts.add_argument(f"--user-data-dir={self.profile}")
        # the driver in a session of its own: every browser process stays in it, also one its
        # zygote forked and the OS re-parented (not a descendant by ppid any more)
        self.driver = webdriver.Chrome(
            service=Service(_unprivileged_driver(), popen_kw={"start_new_session": True}),
            options=opts)
        self.driver.set_script_timeout(10)
        self.driver.get(url)
        self.at_normal_priority()

    def at_normal_priority(self) -> None:
        """Every thread of every browser process at nice 0 (see the module's docstring)."""
        for pid in self.processes():
            try:
                tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
            except OSError:
                continue
            for tid in tids:
                try:
                    os.setpriority(os.PRIO_PROCESS, tid, 0)   # Linux: one thread's nice
                except OSError:
                    pass   # gone meanwhile

    def el(self, element_id: str):
        return self.driver.find_element(By.ID, element_id)

    def text(self, element_id: str) -> str:
        return self.el(element_id).text

    def js(self, script: str, *args):
        return self.driver.execute_script(script, *args)

    def wait_for(self, what: Callable[[], object], timeout: float, label: str):
        """Until what() is truthy (its value), else AssertionError naming `label`."""
        end, last = time.monotonic() + timeout, None
        while time.monotonic() < end:
            try:
                last = what()
                if last:
                    return last
            except Exception as exc:  # noqa: BLE001 -- the page is still building
                last = exc
            time.sleep(0.05)
        raise AssertionError(f"the page did not show {label} within {timeout} s (last: {last!r})")

    def processes(self) -> list[int]:
        """Process ids of the browser itself (every chromium process of the driver's session),
        not the driver."""
        sid = self.driver.service.process.pid
        return [pid for pid, s in _sessions().items() if s == sid and pid != sid]

    def signal_browser(self, sig: int, pids: Optional[list[int]] = None) -> None:
        """`sig` to every browser process (`pids`: those, found beforehand -- finding them reads
        all of /proc, tens of milliseconds on a loaded machine)."""
        for pid in self.processes() if pids is None else pids:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass

    def close(self) -> None:
        try:
            self.signal_browser(signal.SIGCONT)     # a frozen one must be able to die
            self.driver.quit()
        except Exception:  # noqa: BLE001 -- a killed browser cannot be quit politely
            try:
                self.driver.service.stop()
            except Exception:  # noqa: BLE001
                pass
            for pid in self.processes():
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        shutil.rmtree(self.profile, ignore_errors=True)


def _sessions() -> dict[int, int]:
    """pid -> session id of every process (/proc/<pid>/stat)."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # the command name is in parentheses and may hold spaces: the fields after its ')' are
        # state, ppid, pgrp, session, ...
        out[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[3])
    return out


def desk_url(output: Callable[[], str], timeout: float = 20.0) -> Optional[str]:
    """The page's URL from a desk process's log line 'control desk on http://...'."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for line in output().splitlines():
            if "control desk on http://" in line:
                return line.split("control desk on ", 1)[1].split()[0]
        time.sleep(0.1)
    return None
