"""Shared helpers of the browser test, the benchmark and the screenshot: start the console as a
subprocess on a free port, and launch Debian's headless Chromium through Playwright."""
from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHROMIUM = os.environ.get("TACTILE_CHROMIUM", "/usr/bin/chromium")
# A lean but real headless browser (docs/performance.md):
# - WebGL in SwiftShader (software Vulkan behind ANGLE), as on a machine without a GPU;
# - the compositor on the same GPU process (no --disable-gpu): with software compositing,
#   Chromium reads every WebGL frame back into the page's main thread (glReadPixels), which
#   blocked that thread, and with it the console's websocket updates, for most of each frame;
# - no background networking (the machines have no internet; Chromium would keep retrying).
CHROMIUM_ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-component-update",
                 "--no-first-run", "--disable-sync", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def _unprivileged_chromium() -> str:
    """Chromium raises its GPU and browser threads to nice -8 when it may; as root (the test
    machines) it may, which a desktop user's browser cannot, and the software-WebGL GPU process
    then starves the console (nice 0). A wrapper without CAP_SYS_NICE keeps it at the priority
    an ordinary user's browser gets. TACTILE_CHROMIUM_PRIVILEGED=1 skips the wrapper."""
    setpriv = shutil.which("setpriv")
    if os.geteuid() != 0 or not setpriv or os.environ.get("TACTILE_CHROMIUM_PRIVILEGED") == "1":
        return CHROMIUM
    path = Path(tempfile.gettempdir()) / f"tactile-chromium-{os.getuid()}.sh"
    body = f'#!/bin/sh\nexec {setpriv} --bounding-set -sys_nice --inh-caps -sys_nice -- {CHROMIUM} "$@"\n'
    if not path.exists() or path.read_text() != body:
        tmp = path.with_suffix(f".{os.getpid()}")
        tmp.write_text(body)
        tmp.chmod(0o755)
        tmp.replace(path)
    return str(path)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ConsoleProcess:
    """``python -m console serve --port N`` as a subprocess; ``url`` once it printed it."""

    def __init__(self, port: int | None = None, task: str = "edge-servo", timeout_s: float = 120.0,
                 env: dict[str, str] | None = None, args: tuple[str, ...] = ()):
        self.port = port or free_port()
        env = dict(os.environ, PYTHONUNBUFFERED="1", **(env or {}))
        self.log_path = Path(os.environ.get("TMPDIR", "/tmp")) / f"tactile-console-{self.port}.log"
        self.log = open(self.log_path, "w+")
        self.proc = subprocess.Popen([sys.executable, "-m", "console", "serve", "--port", str(self.port),
                                      "--task", task, *args], cwd=ROOT, env=env, stdout=self.log,
                                     stderr=subprocess.STDOUT, text=True)
        self.url = self._wait_url(timeout_s)

    def _wait_url(self, timeout_s: float) -> str:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"console exited with {self.proc.returncode}:\n{self.output()}")
            m = re.search(r"open (http://\S+)", self.output())
            if m:
                return m.group(1)
            time.sleep(0.2)
        raise TimeoutError(f"console printed no URL in {timeout_s} s:\n{self.output()}")

    def output(self) -> str:
        return self.log_path.read_text()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 30.0) -> int | None:
        """SIGTERM, then the exit code (killed if it takes longer than ``timeout_s``)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.log.close()
        return self.proc.returncode


def launch(playwright, **kw):
    return playwright.chromium.launch(executable_path=_unprivileged_chromium(), args=CHROMIUM_ARGS,
                                      headless=True, **kw)
