"""Every shell command in README.md and docs/*.md runs as written in the README's environment.

The commands are the lines of the shell blocks (fenced ``sh``/``bash``/``console`` blocks, and
indented or unlabelled blocks whose first line starts like a command). Each must start with
``uv run PROGRAM`` where PROGRAM is installed in the project environment (a ``vslog`` command
must exist), or be one of the set-up lines that install that environment (``SETUP``).

Then the fast ones run as a newcomer would: the README's first, in a directory of their own; then
each of docs/*.md in a copy of that directory (what the README left, as a reader who did its
session has it), one copy per document, so that a document whose commands would overwrite the
README's outputs, or another document's, fails here as it would for a reader (exit 2). Without a
display; every command must exit 0. Two substitutions, and only these, are made:

- ``uv run PROGRAM`` runs PROGRAM from this test's environment (the project's ``.venv``, whose
  ``bin`` is put first on ``PATH``): ``uv run`` outside the project directory would not find it.
- ``MAPPED``: the README's main job (robosuite, about a minute of simulation per law) runs
  with ``--backend kinematic`` (the same experiment without physics), so that the commands
  after it have runs to read.

A file a document asks the reader to write ("Save this as `mine.toml`:" before a fenced block)
is written into the directory, as the reader would, before that document's commands run.

A short robosuite ``run`` (at most ``SHORT_ROBOSUITE_STEPS`` iterations: a worked example) runs as
written. Every other command is either run or skipped for a reason listed in ``skip_reason``. A command
that reads what a skipped command would have written (the log of a robosuite run, a bag exported
from it) is skipped too: the file there, if any, is not the one the document means.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from vslog.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BIN = Path(sys.executable).parent

#: what a shell line in an unlabelled or indented block starts with
STARTERS = ("uv ", "python3 ", "pipx ", "sudo ", "vslog ", "rerun ", "pip ", "$ ")
SHELL_LANGS = {"sh", "bash", "shell", "console"}

#: set-up lines: they install uv and the system libraries, i.e. the environment itself
SETUP = ("python3 -m pip install uv", "python3 -m venv ", "pipx install uv", "sudo apt-get install ")

#: the README's main job -> what this test runs instead (the module docstring says why)
MAPPED = {
    "uv run vslog run --law both --calibration rough --out runs":
        "uv run vslog run --law both --calibration rough --out runs --backend kinematic",
}

#: vslog commands fast enough to run here (kinematic `run` and `view --save` too, see run_reason)
FAST = {"info", "report", "check", "compare", "export", "import", "replay"}

#: commands that exit other than 0 as written, and why (a comparison of two laws: they differ)
EXPECTED_EXIT = {
    "uv run vslog compare runs/stacked_mono.mcap replays/real_stereo.mcap": 1,
    "uv run vslog compare own/real_stereo.mcap own/replays/stacked_mono.mcap": 1,
}
#: a robosuite run this short (both phases) is a worked example: it runs as written
SHORT_ROBOSUITE_STEPS = 200

#: placeholders of a synopsis: RUN.mcap, DIR, FILE.rrd, PORT, [--json], ...
PLACEHOLDER = re.compile(r"\b(RUN2?|DIR|FILE|PORT|PATH|BASELINE|CANDIDATE|SESSION_BAG|TOPICS)\b|\[|\.\.\.")


@dataclass(frozen=True)
class Command:
    doc: str
    line: int
    text: str  # comments and continuation lines resolved

    def __str__(self) -> str:
        return f"{self.doc}:{self.line}: {self.text}"


def shell_blocks(text: str) -> list[tuple[int, list[str]]]:
    """(first line number, lines) of each shell block of a Markdown document."""
    lines = text.splitlines()
    blocks: list[tuple[int, list[str]]] = []
    i = 0
    while i < len(lines):
        fence = re.match(r"^\s*(```+|~~~+)\s*([\w-]*)", lines[i])
        if fence:
            lang = fence.group(2).lower()
            j = i + 1
            while j < len(lines) and not lines[j].strip().startswith(fence.group(1)):
                j += 1
            body = lines[i + 1:j]
            first = next((b.strip() for b in body if b.strip()), "")
            if lang in SHELL_LANGS or (lang == "" and first.startswith(STARTERS)):
                blocks.append((i + 2, body))
            i = j + 1
            continue
        if lines[i].startswith("    ") and lines[i].strip() and (i == 0 or not lines[i - 1].strip()):
            j = i
            while j < len(lines) and (lines[j].startswith("    ") or not lines[j].strip()):
                j += 1
            body = [b[4:] for b in lines[i:j]]
            if body[0].strip().startswith(STARTERS):
                blocks.append((i + 1, body))
            i = j
            continue
        i += 1
    return blocks


def commands(path: Path, name: str | None = None) -> list[Command]:
    """The commands of a document: one per line, a trailing backslash continues the line."""
    name = name or str(path.relative_to(ROOT))
    out = []
    for start, body in shell_blocks(path.read_text(encoding="utf-8")):
        pending, first = "", start
        for k, raw in enumerate(body):
            line = raw.strip()
            if line.startswith("$ "):
                line = line[2:]
            if not pending:
                first = start + k
            if line.endswith("\\"):
                pending += line[:-1].rstrip() + " "
                continue
            text = strip_comment(pending + line).strip()
            pending = ""
            if text:
                out.append(Command(name, first, text))
    return out


def strip_comment(line: str) -> str:
    """The line without its ``# comment`` (a ``#`` starting a word outside quotes, as bash reads it)."""
    quote = ""
    for k, ch in enumerate(line):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or line[k - 1].isspace()):
            return line[:k]
    return line


def saved_files(path: Path) -> list[tuple[str, str]]:
    """(name, text) of each fenced block that the paragraph before it asks to save as `name`."""
    out = []
    for m in re.finditer(r"[Ss]ave (?:this|it) as `([^`]+)`[^`]*?(?:`[^`]*`[^`]*?)*?\n\s*\n?```[\w-]*\n(.*?)```",
                         path.read_text(encoding="utf-8"), flags=re.S):
        out.append((m.group(1), m.group(2)))
    return out


ALL = [c for doc in DOCS for c in commands(doc)]


def test_the_docs_have_commands_to_check() -> None:
    names = {c.doc for c in ALL}
    assert {"README.md", "docs/report.md", "docs/viewer.md"} <= names, names
    assert any(c.text in MAPPED for c in ALL), "the README's main job moved: update MAPPED"


def program_problem(cmd: Command) -> str | None:
    """Why the command does not start with something installed here (None: it does)."""
    if cmd.text.startswith(SETUP):
        return None
    words = without_environment(shlex.split(cmd.text))
    if words[:2] != ["uv", "run"] or len(words) < 3:
        return "does not start with `uv run` (the README's environment)"
    prog = words[2]
    if not (BIN / prog).exists():
        return f"`{prog}` is not installed in the project environment"
    if prog == "vslog" and len(words) > 3 and not words[3].startswith("-") and words[3] not in COMMANDS:
        return f"`vslog {words[3]}` is not a vslog command"
    return None


def test_every_doc_command_starts_with_something_installed() -> None:
    problems = [f"{c}: {p}" for c in ALL if (p := program_problem(c))]
    assert not problems, "\n".join(problems)


def without_environment(words: list[str]) -> list[str]:
    """The command's words after its leading ``NAME=value`` assignments (as bash reads them)."""
    k = 0
    while k < len(words) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*=.*", words[k]):
        k += 1
    return words[k:]


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def skip_reason(cmd: Command) -> str | None:
    """Why this command is not run here (None: it is run). Every reason is one of these."""
    text = MAPPED.get(cmd.text, cmd.text)
    if text.startswith(SETUP):
        return "set-up: installs the environment this test runs in"
    words = without_environment(shlex.split(text))
    prog, rest = words[2], words[3:]
    if PLACEHOLDER.search(text):
        return "a synopsis with placeholders (RUN.mcap, DIR, [...]), not a command to copy"
    if prog == "pytest":
        return "the test suite itself"
    if prog == "rerun":
        return "the native Rerun viewer: needs a display"
    if prog == "python" and rest and rest[0] in {name for name, _ in saved_files(ROOT / cmd.doc)}:
        return None  # a script the document asks the reader to save
    if prog != "vslog":
        return f"`{prog}` (a script or a benchmark): covered by its own tests, not run here"
    sub = rest[0] if rest else ""
    if "--serve" in rest or (sub == "run" and "--rerun" in rest and "serve" in rest):
        return "serves a web viewer until Ctrl-C"
    if has_display() and (sub == "view" and "--save" not in rest or "spawn" in rest):
        return "opens the native viewer on this display"
    if sub == "bench":
        return "a benchmark: it measures (minutes on the robosuite backend)"
    if sub == "run":
        backend = rest[rest.index("--backend") + 1] if "--backend" in rest else "robosuite"
        if backend == "kinematic" or _steps(rest) <= SHORT_ROBOSUITE_STEPS:
            return None
        return "robosuite backend: minutes of simulation per law"
    if sub == "view":
        return None  # --save, or (without a display) the saved default
    if sub in FAST:
        return None
    return f"`vslog {sub}`: not one of the fast commands this test runs"


def _steps(rest: list[str]) -> int:
    """The iterations of a ``vslog run`` command line (both phases; the paper's 300 + 600 by default)."""
    def opt(name: str, default: int) -> int:
        return int(rest[rest.index(name) + 1]) if name in rest else default
    return opt("--positioning-steps", 300) + opt("--secondary-steps", 600)


#: options whose value is a path a command writes
OUTPUT_OPTIONS = ("--out", "--ros2", "--parquet", "--csv", "--save", "--junit")


def outputs(words: list[str]) -> set[str]:
    """The paths a vslog command line writes: its output options, and ``run``'s ``DIR/<law>.mcap``."""
    if len(words) > 3 and words[3] == "run":  # its directory holds other runs' logs too
        law = words[words.index("--law") + 1] if "--law" in words else "both"
        run_dir = words[words.index("--out") + 1] if "--out" in words else "runs"
        laws = ("stacked_mono", "real_stereo") if law == "both" else (law,)
        return {f"{run_dir}/{name}.mcap" for name in laws}
    return {words[i + 1] for i, w in enumerate(words[:-1]) if w in OUTPUT_OPTIONS}


def reads_stale(words: list[str], stale: set[str]) -> str | None:
    """The first argument that is (or lies under) a path only a skipped command would have written."""
    for w in words[3:]:
        if any(w == p or w.startswith(p.rstrip("/") + "/") for p in stale):
            return w
    return None


@dataclass
class _Session:
    """What the commands run so far have done: run, skipped (with why), and the paths only a
    skipped command would have written (not what the documents mean)."""

    env: dict[str, str]
    ran: list[Command]
    skipped: dict[str, str]
    stale: set[str]

    def follow(self, doc_commands: list[Command], cwd: Path) -> None:
        """Run one document's commands in order in ``cwd``, after writing the files it asks for."""
        for name, text in saved_files(ROOT / doc_commands[0].doc):
            (cwd / name).write_text(text, encoding="utf-8")
        for cmd in doc_commands:
            if program_problem(cmd):
                continue  # reported by test_every_doc_command_starts_with_something_installed
            text = MAPPED.get(cmd.text, cmd.text)
            words = without_environment(shlex.split(text))
            reason = skip_reason(cmd)
            if reason is None and (path := reads_stale(words, self.stale)) is not None:
                reason = f"reads {path}, which a skipped command writes"
            if reason:
                self.skipped[str(cmd)] = reason
                self.stale |= outputs(words) if words[2] == "vslog" else set()
                continue
            self.stale -= outputs(words)
            out = subprocess.run(["bash", "-c", text.removeprefix("uv run ")], cwd=cwd, env=self.env,
                                 capture_output=True, text=True, timeout=1800)
            expected = EXPECTED_EXIT.get(cmd.text, 0)
            assert out.returncode == expected, f"{cmd} (in {cwd.name}/)\nexit {out.returncode}\n{out.stderr[-2000:]}"
            assert "Traceback" not in out.stderr, f"{cmd}\n{out.stderr[-2000:]}"
            self.ran.append(cmd)


@pytest.mark.slow
def test_the_fast_commands_run_as_written_in_order(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PATH=f"{BIN}{os.pathsep}{env.get('PATH', '')}", RERUN_ANALYTICS="off", MUJOCO_GL="egl",
               PYOPENGL_PLATFORM="egl")
    session = _Session(env, [], {}, set())
    by_doc: dict[str, list[Command]] = {}
    for cmd in ALL:
        by_doc.setdefault(cmd.doc, []).append(cmd)
    readme = tmp_path / "README"
    readme.mkdir()
    session.follow(by_doc.pop("README.md"), readme)
    after_readme = set(session.stale)
    for doc, doc_commands in by_doc.items():
        here = tmp_path / Path(doc).stem
        shutil.copytree(readme, here, symlinks=True)
        session.stale = set(after_readme)
        session.follow(doc_commands, here)
    docs_run = {c.doc for c in session.ran}
    assert {"README.md", "docs/report.md", "docs/viewer.md", "docs/real-data.md"} <= docs_run, (docs_run,
                                                                                               session.skipped)
    assert (readme / "runs" / "both.rrd").is_file() and (readme / "runs" / "stacked_mono_report").is_dir()


def test_a_commands_leading_environment_is_not_its_program() -> None:
    cmd = Command("README.md", 1, 'OPENBLAS_CORETYPE=Nehalem A_1="x y" uv run pytest -m "numerics and not slow"')
    assert program_problem(cmd) is None and skip_reason(cmd) == "the test suite itself"
    assert without_environment(["uv", "run", "vslog", "--out=x"]) == ["uv", "run", "vslog", "--out=x"]


@pytest.mark.parametrize("line, expected", [
    ("uv run vslog check runs/*.mcap     # the claims", "uv run vslog check runs/*.mcap"),
    ("uv run vslog report a.mcap --json > 'x # y.json'", "uv run vslog report a.mcap --json > 'x # y.json'"),
    ("uv run vslog view a#b.mcap", "uv run vslog view a#b.mcap"),
    ("# only a comment", ""),
])
def test_comments_are_stripped_but_not_inside_words(line: str, expected: str) -> None:
    assert strip_comment(line).strip() == expected


def test_blocks_are_found_fenced_and_indented(tmp_path: Path) -> None:
    doc = "\n".join([
        "Text.", "", "    uv run vslog info runs/a.mcap   # one", "    uv run vslog check \\", "      runs/*.mcap", "",
        "Math, not a command:", "", "    L_i = [[-Fu/z, 0]]", "",
        "```bash", "uv run vslog compare a.mcap b.mcap", "```",
        "```python", "import vslog", "```", "```", "uv run vslog info x.mcap", "```",
    ])
    p = tmp_path / "probe.md"
    p.write_text(doc)
    texts = [c.text for c in commands(p, "probe.md")]
    assert texts == ["uv run vslog info runs/a.mcap", "uv run vslog check runs/*.mcap",
                     "uv run vslog compare a.mcap b.mcap", "uv run vslog info x.mcap"]



def test_a_file_to_save_is_found(tmp_path: Path) -> None:
    doc = tmp_path / "probe.md"
    doc.write_text("Save this as `mine.toml`: the left camera\nmoved (`a` b).\n\n```toml\nname = \"mine\"\n```\n")
    assert saved_files(doc) == [("mine.toml", 'name = "mine"\n')]


@pytest.mark.parametrize("text, problem", [
    ("vslog run --out runs", "does not start with `uv run`"),
    ("rerun runs/both.rrd", "does not start with `uv run`"),
    ("uv run vslogg info a.mcap", "`vslogg` is not installed"),
    ("uv run vslog reprot a.mcap", "`vslog reprot` is not a vslog command"),
    ("uv run vslog report a.mcap", None),
    ("uv run rerun runs/both.rrd", None),
])
def test_a_command_outside_the_environment_is_found(text: str, problem: str | None) -> None:
    found = program_problem(Command("probe.md", 1, text))
    assert (found is None) if problem is None else (found is not None and problem in found), found
