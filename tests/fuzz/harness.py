"""The fuzzing harness's properties, and the guards that run a case (docs/reliability.md).

A case runs in a sandbox directory (its cwd, and HOME and TMPDIR for a whole-CLI run).
The properties checked for every case:

- no uncaught exception: the stage that reads the input raises nothing but DemoError;
  the CLI prints no traceback;
- the CLI exits 0, 1 or 2;
- every line on stderr is `demo2prog: error|warning|note: ...`; exit 2 is exactly one
  line, `demo2prog: error: FILE[:WHERE]: MESSAGE` (LOCATED_LINE), and a syntax or
  encoding error in a YAML or TOML input names its line;
- nothing written on failure: after a non-zero exit the output directory does not exist;
- no file in the sandbox outside OUT and the cache is created, changed or deleted;
- bounded time (a per-case timeout) and memory (RLIMIT_AS on the process running the case).
"""

from __future__ import annotations

import atexit
import hashlib
import json
import os
import re
import resource
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable, Iterator

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
ONTOLOGY = ROOT / "ontology"
EXIT_CODES = (0, 1, 2)
COMPILE = ["compile", "demo.mcap", "--cell", "cell.yaml", "-o", "out"]  # the whole-CLI run of a sandbox's inputs
# FILE, then WHERE (a line[:column], or a topic and time) if any, then the message.
LOCATED_LINE = re.compile(r"^demo2prog: error: (?P<file>[^:\n]+)(?::(?P<where>[^\s:][^\n]*?))?: (?P<message>\S[^\n]*)$")
DIAGNOSTIC_LINE = re.compile(r"^demo2prog: (error|warning|note): \S")
LINE_NUMBER = re.compile(r"^\d+")
POSITIONAL = re.compile(r"not valid (YAML|TOML)|decode|codec|cannot read")  # errors whose position the parser knows
LOADER_TIMEOUT_S = 20.0  # generous: a machine short of memory can take seconds over a 0.5 s read
LOADER_MEMORY = 1 << 30  # on top of what the process already maps when the case starts
CLI_TIMEOUT_S = 180.0
CLI_MEMORY = 6 << 30  # address space of a whole compile (torch maps a lot of it)
HASHED_UP_TO = 1 << 16  # bytes: the snapshot hashes files up to this size
FINDINGS = os.environ.get("FUZZ_FINDINGS")  # a folder: each failing input is saved there


class PropertyFailed(AssertionError):
    """A case broke a property: the message says which, and how to reproduce it;
    `problems` is the short form (which property, and the exception's last line)."""

    def __init__(self, message: str, problems: str = ""):
        super().__init__(message)
        self.problems = problems or message


# ------------------------------------------------------------------ the sandbox


@dataclass
class Sandbox:
    """A case's own folder: the inputs are copied into it, OUT and the cache live in it."""

    root: Path
    allowed: tuple[str, ...] = ()  # relative paths the case may write (OUT, the cache)

    def path(self, name: str) -> Path:
        return self.root / name

    def write(self, name: str, data: bytes | str) -> Path:
        target = self.root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, str):
            data = data.encode("utf-8", "surrogatepass")
        target.write_bytes(data)
        return target

    def copy_example(self, example: str, with_demo: bool = False) -> None:
        """An example's files (cell, ontologies, camera, ...), its recording if asked."""
        for source in sorted((EXAMPLES / example).iterdir()):
            if source.suffix != ".mcap" or (with_demo and source.name == "demo.mcap"):
                self.copy(source, source.name)

    def copy(self, source: Path, name: str) -> Path:
        target = self.root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, target)
        return target


def snapshot(root: Path) -> dict[str, tuple]:
    """Every entry under `root`: kind, size, mtime and content hash (links: their target)."""
    entries: dict[str, tuple] = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = Path(folder) / name
            entries[str(path.relative_to(root))] = _entry(path)
    return entries


def _entry(path: Path) -> tuple:
    info = path.lstat()
    if path.is_symlink():
        return ("link", os.readlink(path))
    if path.is_dir():
        return ("dir",)
    if info.st_size > HASHED_UP_TO:  # a big input: a change of it changes its size or mtime
        return ("file", info.st_size, info.st_mtime_ns, info.st_ino)
    return ("file", info.st_size, info.st_mtime_ns, hashlib.sha1(path.read_bytes()).hexdigest())


def touched(before: dict[str, tuple], after: dict[str, tuple], allowed: tuple[str, ...]) -> list[str]:
    """The entries created, changed or deleted outside the allowed paths (a folder made
    to hold an allowed path, e.g. build/ for build/job, is allowed too)."""
    changed = [p for p in set(before) | set(after) if before.get(p) != after.get(p)]
    return sorted(p for p in changed if not _allowed(p, allowed, after.get(p)))


def _allowed(path: str, allowed: tuple[str, ...], now: tuple | None) -> bool:
    inside = any(path == a or path.startswith(a.rstrip("/") + "/") for a in allowed)
    holds = now == ("dir",) and any(a.startswith(path.rstrip("/") + "/") for a in allowed)
    return inside or holds


# ------------------------------------------------------- in-process (forked) guard


@dataclass
class Outcome:
    """What the reading stage did with a case: ok, error (a DemoError), or a failure kind."""

    kind: str  # ok | error | crash | timeout | memory | died
    text: str = ""


def run_guarded(work: Callable[[], object], cwd: Path, timeout_s: float = LOADER_TIMEOUT_S, memory: int = LOADER_MEMORY) -> Outcome:
    """Run `work` in a forked child with cwd `cwd`, an address-space limit and a timeout.

    The fork keeps a hang in C code, a segfault or a memory blow-up out of the test process."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        os.close(read_end)
        _child(work, cwd, memory, write_end)
    os.close(write_end)
    try:
        data = _read_until(read_end, timeout_s)
    finally:
        os.close(read_end)
    if data is None:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        return Outcome("timeout", f"no result within {timeout_s:.0f} s")
    _, status = os.waitpid(pid, 0)
    if not data:
        return Outcome("died", f"the child process ended with status {status} and no result")
    kind, text = json.loads(data)
    return Outcome(kind, text)


def _child(work: Callable[[], object], cwd: Path, memory: int, write_end: int) -> None:
    try:
        _limit_memory(memory)
        os.chdir(cwd)
        result = _attempt(work)
        os.write(write_end, json.dumps(result).encode())
    finally:
        os._exit(0)


def _attempt(work: Callable[[], object]) -> tuple[str, str]:
    from demo2prog.diagnostics import DemoError

    try:
        work()
    except DemoError as error:
        return ("error", str(error))
    except MemoryError:
        return ("memory", traceback.format_exc(limit=8) + "MemoryError: the case needs more than the memory bound")
    except BaseException:  # noqa: BLE001 - any other exception is what the harness looks for
        return ("crash", traceback.format_exc(limit=8))
    return ("ok", "")


def _limit_memory(extra: int) -> None:
    mapped = _mapped_bytes()
    resource.setrlimit(resource.RLIMIT_AS, (mapped + extra, resource.RLIM_INFINITY))


def _mapped_bytes() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    return 0


def _read_until(fd: int, timeout_s: float) -> bytes | None:
    """All the child writes before it closes the pipe, or None after `timeout_s`."""
    chunks: list[bytes] = []
    deadline = _now() + timeout_s
    while True:
        left = deadline - _now()
        if left <= 0:
            return None
        ready, _, _ = select.select([fd], [], [], left)
        if ready:
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                return b"".join(chunks)
            chunks.append(chunk)


def _now() -> float:
    return time.monotonic()


def check_loader(outcome: Outcome, case: str, text_inputs: tuple[str, ...] = ()) -> None:
    """The in-process property: success, or a DemoError whose message is one located line."""
    if outcome.kind == "ok":
        return
    if outcome.kind != "error":
        last = [line for line in outcome.text.splitlines() if line.strip()][-1:] or [""]
        raise PropertyFailed(f"{case}: {outcome.kind}: {outcome.text}", f"{outcome.kind}: {last[0]}")
    problem = _line_problem(f"demo2prog: error: {outcome.text}", text_inputs)
    if problem:
        raise PropertyFailed(f"{case}: {problem}: {outcome.text!r}", problem)


def _line_problem(line: str, text_inputs: tuple[str, ...]) -> str | None:
    found = LOCATED_LINE.match(line)
    if not found:
        return "the error is not one line `file:where: message`"
    if found["file"] in text_inputs and POSITIONAL.search(line) and not LINE_NUMBER.match(found["where"] or ""):
        return "a syntax or encoding error in a YAML or TOML file that names no line"
    return None


# ------------------------------------------------------------ the whole CLI


@dataclass
class CliRun:
    args: list[str]
    exit_code: int | None  # None: timed out
    stdout: str
    stderr: str
    touched: list[str] = field(default_factory=list)


def run_cli(args: list[str], sandbox: Sandbox, timeout_s: float = CLI_TIMEOUT_S, memory: int = CLI_MEMORY) -> CliRun:
    """`python -m demo2prog.cli ARGS` in the sandbox, this worktree's package first on the path."""
    if not sandbox.path("home").exists():
        shutil.copytree(_home_template(), sandbox.path("home"), symlinks=True)
    sandbox.path("tmp").mkdir(exist_ok=True)
    before = snapshot(sandbox.root)
    env = dict(os.environ, PYTHONPATH=str(ROOT), HOME=str(sandbox.path("home")), TMPDIR=str(sandbox.path("tmp")))
    env.pop("HYPOTHESIS_PROFILE", None)
    command = [sys.executable, "-m", "demo2prog.cli", *args]
    try:
        done = subprocess.run(command, cwd=sandbox.root, env=env, capture_output=True, text=True, errors="replace",
                              timeout=timeout_s, preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (memory, memory)))
        code, out, err = done.returncode, done.stdout, done.stderr
    except subprocess.TimeoutExpired as expired:
        code, out, err = None, _text(expired.stdout), _text(expired.stderr)
    return CliRun(args, code, out, err, touched(before, snapshot(sandbox.root), sandbox.allowed))


@lru_cache(maxsize=None)
def _home_template() -> Path:
    """A HOME as a user's is after the first run: matplotlib (imported by a dependency)
    writes its font cache there once; that cache is made here, so that a write to HOME
    in a case is the compiler's."""
    home = Path(tempfile.mkdtemp(prefix="demo2prog-fuzz-home-"))
    atexit.register(shutil.rmtree, home, True)
    env = dict(os.environ, HOME=str(home))
    env.pop("MPLCONFIGDIR", None)
    subprocess.run([sys.executable, "-c", "import matplotlib.font_manager"], env=env, capture_output=True, check=False)
    return home


def _text(data: bytes | str | None) -> str:
    if isinstance(data, bytes):
        return data.decode("utf-8", "replace")
    return data or ""


def check_cli(run: CliRun, sandbox: Sandbox, outputs: tuple[str, ...], text_inputs: tuple[str, ...] = ()) -> None:
    """The whole-CLI properties; `outputs` are the output folders the command was given."""
    problems = cli_problems(run, sandbox, outputs, text_inputs)
    if problems:
        raise PropertyFailed(f"demo2prog {' '.join(run.args)} (in {sandbox.root}): " + "; ".join(problems)
                             + f"\n--- exit {run.exit_code}, stderr:\n{run.stderr[-3000:]}", "; ".join(problems))


def cli_problems(run: CliRun, sandbox: Sandbox, outputs: tuple[str, ...], text_inputs: tuple[str, ...]) -> list[str]:
    if run.exit_code is None:
        return [f"no exit within {CLI_TIMEOUT_S:.0f} s"]
    problems = [] if run.exit_code in EXIT_CODES else [f"exit status {run.exit_code}"]
    lines = run.stderr.splitlines()
    if "Traceback (most recent call last)" in run.stderr or "MemoryError" in run.stderr:
        problems.append("an uncaught exception")
    problems += [f"a stderr line that is no diagnostic: {line[:120]!r}" for line in lines if not DIAGNOSTIC_LINE.match(line)][:1]
    if run.exit_code == 2:
        problems += _exit_two_problems(lines, text_inputs)
    if run.exit_code != 0:
        problems += [f"{out} exists after a failure" for out in outputs if sandbox.path(out).exists()]
    problems += [f"touched outside OUT and the cache: {path}" for path in run.touched[:5]]
    return problems


def _exit_two_problems(lines: list[str], text_inputs: tuple[str, ...]) -> list[str]:
    if len(lines) != 1:
        return [f"exit 2 with {len(lines)} lines on stderr (one expected)"]
    problem = _line_problem(lines[0], text_inputs)
    return [problem] if problem else []


# --------------------------------------------------------------- findings


def save_finding(family: str, name: str, data: bytes | str, problems: str, message: str) -> None:
    """With FUZZ_FINDINGS set, keep a failing input and what it did, one file per cause;
    as hypothesis shrinks, a later (smaller) case of the same cause replaces it."""
    if not FINDINGS:
        return
    folder = Path(FINDINGS)
    folder.mkdir(parents=True, exist_ok=True)
    stem = f"{family}-{hashlib.sha1(_signature(problems).encode()).hexdigest()[:8]}"
    (folder / f"{stem}{Path(name).suffix or '.bin'}").write_bytes(data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data)
    (folder / f"{stem}.txt").write_text(f"{problems}\n\n{message}\n")


def _signature(problems: str) -> str:
    """What two failures of one cause share: the problems with numbers and quoted values taken out."""
    return re.sub(r"'[^']*'|\"[^\"]*\"|\d+", "_", " ".join(problems.split()))[:200]


# ------------------------------------------------------------- running a case

STATS = os.environ.get("FUZZ_STATS")  # a file: one JSON line per case (benchmarks/fuzz_figures.py)
KEEP_GOING = bool(os.environ.get("FUZZ_KEEP_GOING"))  # record a failure and go on (for the figures), not raise


@contextmanager
def sandbox_in(base: Path, allowed: tuple[str, ...] = ()) -> Iterator[Sandbox]:
    """A fresh sandbox under `base`, removed when the case is done."""
    root = Path(tempfile.mkdtemp(dir=base, prefix="case-"))
    try:
        yield Sandbox(root, allowed)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def loader_case(family: str, sandbox: Sandbox, work: Callable[[], object], finding: tuple[str, bytes | str],
                text_inputs: tuple[str, ...] = ()) -> Outcome:
    """Run the reading stage on a case in-process (forked) and check its property; a
    failure is saved (FUZZ_FINDINGS) as `finding` (file name, contents) and raised."""
    before, start = snapshot(sandbox.root), _now()
    outcome = run_guarded(work, sandbox.root)
    try:
        check_loader(outcome, family, text_inputs)
        _untouched(before, sandbox)
    except PropertyFailed as failure:
        _failed(family, "loader", start, finding, failure)
        if not KEEP_GOING:
            raise
        return Outcome("failed", str(failure))
    record(family, "loader", "accepted" if outcome.kind == "ok" else "refused", _now() - start, message=outcome.text)
    return outcome


def _untouched(before: dict[str, tuple], sandbox: Sandbox) -> None:
    changed = touched(before, snapshot(sandbox.root), sandbox.allowed)
    if changed:
        raise PropertyFailed(f"reading the input touched {', '.join(changed[:5])}", "reading the input touched a file")


def cli_case(family: str, sandbox: Sandbox, args: list[str], outputs: tuple[str, ...], finding: tuple[str, bytes | str],
             text_inputs: tuple[str, ...] = ()) -> CliRun:
    """Run the whole CLI on a case and check its properties (saved and raised as above)."""
    start = _now()
    run = run_cli(args, sandbox)
    try:
        check_cli(run, sandbox, outputs, text_inputs)
    except PropertyFailed as failure:
        _failed(family, "cli", start, finding, failure)
        if not KEEP_GOING:
            raise
        return run
    errors = [line for line in run.stderr.splitlines() if line.startswith("demo2prog: error:")]
    record(family, "cli", f"exit {run.exit_code}", _now() - start, message=errors[0] if errors else "")
    return run


def _failed(family: str, stage: str, start: float, finding: tuple[str, bytes | str], failure: PropertyFailed) -> None:
    record(family, stage, "FAILED", _now() - start, failure.problems)
    save_finding(family, finding[0], finding[1], failure.problems, str(failure))


def record(family: str, stage: str, result: str, seconds: float, note: str = "", message: str = "") -> None:
    """One line of FUZZ_STATS: the case's family, stage, result and time, the signature
    of a failure, the error message of a refusal."""
    if not STATS:
        return
    line = {"family": family, "stage": stage, "result": result, "seconds": round(seconds, 4),
            "signature": _signature(note) if note else "", "message": message[:300]}
    with open(STATS, "a", encoding="utf-8") as stream:
        stream.write(json.dumps(line) + "\n")


def read_then_run(family: str, sandbox: Sandbox, work: Callable[[], object], args: list[str], finding: tuple[str, bytes | str],
                  text_inputs: tuple[str, ...] = (), outputs: tuple[str, ...] = ("out",)) -> None:
    """The reading stage on a case; if it accepts it, the whole CLI `args` too."""
    if loader_case(family, sandbox, work, finding, text_inputs).kind == "ok":
        cli_case(family, sandbox, args, outputs, finding, text_inputs)
