"""A warm JVM for HermiT, for processes that classify many knowledge bases (batch builds).

owlready2 runs every HermiT classification as `java ... CommandLine ARGS`: a JVM start,
HermiT's classes loaded and compiled again, about 0.6 s wall and 1 s of CPU on this
project's KBs, where the classification itself takes 40-80 ms once the JVM is warm.
With `keep_warm()` on, those command lines go instead to one long-running JVM per
process (data/HermitServer.java, started in Java's source-file mode) that runs the same
CommandLine with the same arguments. owlready2 still writes the KB, builds the command
and reads HermiT's answer, so the inferences are the ones a fresh JVM gives.

If the warm JVM cannot start (a Java runtime without the compiler module) or dies, the
command runs the ordinary way, so a build never depends on it.

The same server explains an inconsistency (`explain`): HermiT, run again and again on
subsets of the KB's axioms, narrows them to a minimal set that is still inconsistent.
A compile that is not warm starts a server for that and stops it after.
"""

from __future__ import annotations

import atexit
import contextlib
import subprocess
import threading
from pathlib import Path
from typing import Iterator

HERMIT_MAIN = "org.semanticweb.HermiT.cli.CommandLine"
SERVER_SOURCE = Path(__file__).parent / "data" / "HermitServer.java"
# HermiT's work per KB is tens of milliseconds: code compiled by C2 never pays back the
# CPU its compiler threads take (4-5x the reasoning itself), nor do G1's helper threads.
# C1 and the serial collector cut a warm request's CPU from ~0.23 s to ~0.045 s.
SERVER_JVM_OPTIONS = ("-XX:TieredStopAtLevel=1", "-XX:+UseSerialGC")


class ServerGone(Exception):
    """The warm JVM ended or never started; the caller runs the command the ordinary way."""


class WarmHermit:
    """One HermiT JVM kept alive, answering CommandLine argument lists one at a time."""

    def __init__(self, jvm_command: list[str]):
        """`jvm_command`: owlready2's command up to HermiT's main class (java, -Xmx, -cp)."""
        java, *options = jvm_command
        self._process = subprocess.Popen(
            [java, *SERVER_JVM_OPTIONS, *options, str(SERVER_SOURCE)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
        )

    def run(self, arguments: list[str]) -> tuple[bool, bytes]:
        """(succeeded, what HermiT printed) for one CommandLine run."""
        try:
            self._process.stdin.write(("\t".join(arguments) + "\n").encode())
            self._process.stdin.flush()
            header = self._process.stdout.readline().split()
        except (BrokenPipeError, OSError) as error:
            raise ServerGone(str(error)) from None
        if len(header) != 2:
            raise ServerGone("no answer")
        body = self._read(int(header[1]))
        return header[0] == b"ok", body

    def _read(self, size: int) -> bytes:
        chunks, left = [], size
        while left:
            chunk = self._process.stdout.read(left)
            if not chunk:
                raise ServerGone("answer cut short")
            chunks.append(chunk)
            left -= len(chunk)
        return b"".join(chunks)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._process.stdin.close()
        try:
            self._process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()


class _Servers:
    """The warm JVMs of this process, one per JVM command (java, memory, classpath)."""

    def __init__(self) -> None:
        self.enabled = False
        self._lock = threading.Lock()
        self._running: dict[tuple[str, ...], WarmHermit] = {}
        self._broken: set[tuple[str, ...]] = set()

    def run(self, command: list[str], **kwargs) -> bytes:
        """`subprocess.check_output` for a HermiT command line, through a warm JVM when it can."""
        split = command.index(HERMIT_MAIN)
        key, arguments = tuple(command[:split]), command[split + 1:]
        line_safe = not any("\t" in a or "\n" in a for a in arguments)  # the protocol's separators
        with self._lock:
            if line_safe and key not in self._broken:
                for _ in range(2):  # a JVM that died is started again once
                    try:
                        succeeded, printed = self._server(key).run(arguments)
                    except ServerGone:
                        self._running.pop(key).close()
                        continue
                    if not succeeded:
                        raise subprocess.CalledProcessError(1, command, output=printed)
                    return printed
                self._broken.add(key)
        return subprocess.check_output(command, **kwargs)

    def _server(self, key: tuple[str, ...]) -> WarmHermit:
        if key not in self._running:
            self._running[key] = WarmHermit(list(key))
        return self._running[key]

    def explain(self, key: tuple[str, ...], arguments: list[str]) -> bytes | None:
        """What the server answers to `explain` arguments, or None if it failed or cannot start."""
        with self._lock:
            warm = self.enabled and key not in self._broken
            try:
                server = self._server(key) if warm else WarmHermit(list(key))
            except OSError:  # no java
                return None
            try:
                succeeded, printed = server.run(arguments)
            except ServerGone:
                if warm:
                    self._running.pop(key).close()
                return None
            finally:
                if not warm:
                    server.close()
            return printed if succeeded else None

    def close(self) -> None:
        with self._lock:
            for server in self._running.values():
                server.close()
            self._running.clear()
            self._broken.clear()


_SERVERS = _Servers()
atexit.register(_SERVERS.close)


class _RoutedSubprocess:
    """Stands in for the `subprocess` module inside owlready2.reasoning: while warm JVMs
    are on, HermiT's command lines go to one; everything else goes to the real module."""

    def __getattr__(self, name: str):
        return getattr(subprocess, name)

    @staticmethod
    def check_output(command, **kwargs):
        if _SERVERS.enabled and HERMIT_MAIN in command:
            return _SERVERS.run(list(command), **kwargs)
        return subprocess.check_output(command, **kwargs)


def explain(jvm_command: list[str], ntriples: str, unsatisfiable: str | None = None) -> list[tuple[str, list[str]]] | None:
    """A minimal set of the file's axioms that is inconsistent (or in which the class
    `unsatisfiable` has no member): each axiom in Manchester syntax with the IRIs it
    names. None if the explanation could not be computed."""
    arguments = ["explain", ntriples, unsatisfiable or "-"]
    if any("\t" in a or "\n" in a for a in arguments):
        return None
    answer = _SERVERS.explain(tuple(jvm_command), arguments)
    if answer is None:
        return None
    axioms = []
    for line in answer.decode("utf-8", "replace").splitlines():
        text, _, iris = line.partition("\t")
        axioms.append((text, iris.split()))
    return axioms


def route_if_warm() -> None:
    """Called before an owlready2 reasoner run (kb.py): while warm JVMs are on, owlready2's
    HermiT command lines go through `_RoutedSubprocess` from now on."""
    if _SERVERS.enabled:
        import owlready2.reasoning as reasoning

        if not isinstance(reasoning.subprocess, _RoutedSubprocess):
            reasoning.subprocess = _RoutedSubprocess()


@contextlib.contextmanager
def keep_warm() -> Iterator[None]:
    """Within this block HermiT runs of this process share a warm JVM, which ends with the block."""
    previous = _SERVERS.enabled
    enable_for_process()
    try:
        yield
    finally:
        _SERVERS.enabled = previous
        if not previous:
            _SERVERS.close()


def enable_for_process() -> None:
    """HermiT runs of this process share a warm JVM until the process ends (build workers)."""
    _SERVERS.enabled = True
