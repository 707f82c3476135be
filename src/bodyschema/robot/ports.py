"""YARP itself: its Python bindings, the name server, ports and their connections.

The bindings come with the optional extra (``pip install 'bodyschema[yarp]'``, or ``make yarp``, which
builds YARP from PyPI's ``yarp-middleware`` source distribution). Without them :func:`yarp_module`
raises :class:`RobotError` naming ``make yarp``; nothing else in bodyschema needs YARP.

A name server must be running (``yarpserver``) and known to this process: YARP reads its address from
``$YARP_CONFIG_HOME/<namespace>.conf`` (the namespace from ``$YARP_NAMESPACE`` or
``yarp_namespace.conf``). :class:`LocalServer` starts a private one on 127.0.0.1, on a free TCP port,
in its own configuration folder and namespace, for tests and trials away from a robot.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

from bodyschema.errors import BodyschemaError

__all__ = [
    "INSTALL_HINT",
    "Dumpers",
    "LocalServer",
    "RobotError",
    "connect",
    "network",
    "tool",
    "yarp_module",
]

INSTALL_HINT = "YARP is not installed: run 'make yarp' (or pip install 'bodyschema[yarp]')"
#: How long (s) a name server may take to answer before :func:`network` gives up.
SERVER_TIMEOUT_S = 5.0


class RobotError(BodyschemaError):
    """YARP is missing, its name server does not answer, or a port cannot be opened or connected."""


def yarp_module() -> ModuleType:
    """The ``yarp`` Python bindings, or :class:`RobotError` with :data:`INSTALL_HINT`.

    Unless ``YARP_QUIET`` is already set, it is set to 1 before the first import (YARP reads it then):
    YARP's log prints its warnings and errors, not a line for every port opened or connected. The tools
    started from this process inherit it."""
    os.environ.setdefault("YARP_QUIET", "1")
    try:
        import yarp  # the optional extra
    except ImportError as exc:
        raise RobotError(INSTALL_HINT) from exc
    return yarp


def tool(name: str) -> str:
    """The path of one of YARP's programs (``yarpserver``, ``yarpdatadumper``, ``yarp``).

    The extra's own binary (``yarp/bin/NAME`` in the bindings' package) first: the ``NAME`` script it
    also puts beside this Python runs that binary as a child, which a signal to the script leaves
    running. Then beside this Python, then on ``PATH``."""
    with contextlib.suppress(RobotError):
        built = Path(yarp_module().__file__).parent / "bin" / name
        if built.is_file() and os.access(built, os.X_OK):
            return str(built)
    here = Path(sys.executable).parent / name
    if here.is_file():
        return str(here)
    found = shutil.which(name)
    if found is None:
        raise RobotError(f"YARP's {name} is not found beside {sys.executable} or on PATH; {INSTALL_HINT}")
    return found


@contextlib.contextmanager
def network(timeout_s: float = SERVER_TIMEOUT_S) -> Iterator[ModuleType]:
    """``yarp.Network`` initialised for the ``with`` block, once its name server answers within
    ``timeout_s``; the bindings module is yielded. No name server configured at all (where YARP itself
    would go on with anonymous ports, which nobody can connect to) is a :class:`RobotError` too."""
    yarp = yarp_module()
    yarp.Network.init()
    try:
        if not yarp.Network.getNameServerContact().isValid():  # YARP would go on with anonymous ports
            raise RobotError(
                f"no YARP name server is configured for namespace {yarp.Network.getNameServerName()}; "
                "start 'yarpserver --write' (or 'yarp conf IP PORT'), or check YARP_CONFIG_HOME and "
                "YARP_NAMESPACE"
            )
        if not yarp.Network.checkNetwork(timeout_s):
            raise RobotError(
                f"no YARP name server answers within {timeout_s:g} s (namespace "
                f"{yarp.Network.getNameServerName()}); start 'yarpserver', or check YARP_CONFIG_HOME and "
                "YARP_NAMESPACE"
            )
        yield yarp
    finally:
        yarp.Network.fini()


def connect(yarp: ModuleType, src: str, dst: str, carrier: str = "tcp") -> None:
    """Connect port ``src`` to ``dst`` (over TCP by default), or :class:`RobotError` naming both."""
    if not yarp.Network.connect(src, dst, carrier):
        raise RobotError(f"cannot connect {src} to {dst}: is {src} open?")


class Dumpers:
    """YARP's own ``yarpdatadumper``, one per port, recording into ``folder`` in the dumper layout:
    ``with Dumpers(folder, {"joints_leftArm": "/icubSim/left_arm/state:o", ...}) as d: d.connect()``.

    Each dumper runs with ``--txTime --rxTime`` as ``/bodyschema/dump/<name>`` and writes
    ``folder/<name>/``. (``yarpdatadumper`` takes ``--dir`` relative to its working directory, a leading
    ``/`` included, so it runs in ``folder``.) :meth:`connect` connects each source once it exists; on
    exit the dumpers are stopped (SIGTERM: they write what they hold and close their files).
    """

    def __init__(
        self, folder: str | os.PathLike[str], ports: dict[str, str], env: dict[str, str] | None = None
    ) -> None:
        self.folder = Path(folder)
        self.ports = dict(ports)
        self.env = env
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def local(self, name: str) -> str:
        return f"/bodyschema/dump/{name}"

    def __enter__(self) -> Dumpers:
        self.folder.mkdir(parents=True, exist_ok=True)
        exe = tool("yarpdatadumper")
        for name in self.ports:
            cmd = [exe, "--name", self.local(name), "--dir", name, "--txTime", "--rxTime"]
            self.procs[name] = subprocess.Popen(
                cmd, cwd=self.folder, env=self.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
            )
        return self

    def connect(self, timeout_s: float = 30.0) -> None:
        """Connect every source port to its dumper, waiting up to ``timeout_s`` for both to exist."""
        yarp = yarp_module()
        yarp.Network.init()
        try:
            deadline = time.monotonic() + timeout_s
            for name, src in self.ports.items():
                dst = self.local(name)
                while not (yarp.Network.exists(src, True) and yarp.Network.exists(dst, True)):
                    if time.monotonic() > deadline or self.procs[name].poll() is not None:
                        raise RobotError(f"{src} or its dumper {dst} is not there after {timeout_s:g} s")
                    time.sleep(0.05)
                connect(yarp, src, dst)
        finally:
            yarp.Network.fini()

    def __exit__(self, *exc: Any) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.terminate()
        for p in self.procs.values():
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LocalServer:
    """A private ``yarpserver`` on 127.0.0.1: ``with LocalServer() as srv:`` sets ``YARP_CONFIG_HOME``
    and ``YARP_NAMESPACE`` in this process's environment (children inherit them) and restores them on
    exit. ``srv.env`` is that environment for other processes; ``srv.port`` the server's TCP port.

    Set it up before this process first initialises YARP's network: YARP reads where its name server
    is when it initialises.
    """

    def __init__(self, namespace: str | None = None, timeout_s: float = 10.0) -> None:
        self.namespace = namespace or f"/bodyschema{os.getpid()}"
        self.timeout_s = timeout_s
        self.port = 0
        self.folder: Path | None = None
        self.env: dict[str, str] = {}
        self._proc: subprocess.Popen[bytes] | None = None
        self._saved: dict[str, str | None] = {}
        self._tmp: tempfile.TemporaryDirectory[str] | None = None

    def __enter__(self) -> LocalServer:
        self._tmp = tempfile.TemporaryDirectory(prefix="bodyschema-yarp-")
        self.folder = Path(self._tmp.name)
        self.port = _free_port()
        self.env = {**os.environ, "YARP_CONFIG_HOME": str(self.folder), "YARP_NAMESPACE": self.namespace}
        cmd = [tool("yarpserver"), "--write", "--ip", "127.0.0.1", "--socket", str(self.port)]
        with open(self.folder / "yarpserver.log", "wb") as log:  # the server keeps its own copy
            self._proc = subprocess.Popen(cmd, env=self.env, stdout=log, stderr=subprocess.STDOUT)
        for key in ("YARP_CONFIG_HOME", "YARP_NAMESPACE"):
            self._saved[key] = os.environ.get(key)
            os.environ[key] = self.env[key]
        try:
            self._wait()
        except BaseException:
            self.__exit__()
            raise
        return self

    def _wait(self) -> None:
        assert self._proc is not None and self.folder is not None
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            if self._proc.poll() is not None:
                text = (self.folder / "yarpserver.log").read_text(errors="replace")[-2000:]
                raise RobotError(f"yarpserver exited with status {self._proc.returncode}: {text}")
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", self.port), 0.2):
                if any(self.folder.glob("*.conf")):
                    return
            time.sleep(0.05)
        raise RobotError(f"yarpserver did not listen on 127.0.0.1:{self.port} within {self.timeout_s:g} s")

    def __exit__(self, *exc: Any) -> None:
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        for key, value in self._saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._saved = {}
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
