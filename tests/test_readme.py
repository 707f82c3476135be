"""The README's commands are real: every ``bodyschema ...`` line of its fenced code blocks parses with
the CLI's own parser and names only options of its sub-command, every ``make`` target it names is in
the Makefile, and every link into ``docs/`` resolves to a file."""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest

from bodyschema.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAKEFILE = ROOT / "Makefile"
DOCS = ROOT / "docs"

#: Tokens that end one shell command (what follows them is another command, or a file).
SHELL_BREAKS = {"&&", "||", ";", "|", ">", ">>", "<", "2>", "&"}


@dataclass(frozen=True)
class Command:
    line: int  # 1-based line of the README where the command starts
    text: str  # the command, continuation lines joined
    argv: tuple[str, ...]  # its words, the program's name first, comments and redirections cut


def _code_lines(path: Path) -> list[tuple[int, str]]:
    """(line number, text) of every line inside a fenced code block of ``path``."""
    out: list[tuple[int, str]] = []
    fence: str | None = None
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        stripped = line.strip()
        m = re.match(r"(`{3,}|~{3,})", stripped)
        if fence is None:
            if m:
                fence = m.group(1)
        elif m and stripped.startswith(fence) and not stripped[len(fence) :].strip():
            fence = None
        else:
            out.append((n, line))
    return out


def _commands(path: Path) -> list[Command]:
    """The shell commands of ``path``'s code blocks: continuations (``\\``) joined, comments skipped."""
    cmds: list[Command] = []
    lines = _code_lines(path)
    i = 0
    while i < len(lines):
        start, text = lines[i]
        # join continuation lines (only within one block: the next line must follow directly)
        while text.rstrip().endswith("\\") and i + 1 < len(lines) and lines[i + 1][0] == lines[i][0] + 1:
            i += 1
            text = text.rstrip()[:-1] + " " + lines[i][1].strip()
        i += 1
        text = text.strip()
        if text.startswith("$ "):
            text = text[2:].strip()
        if not text or text.startswith("#"):
            continue
        try:
            words = shlex.split(text, comments=True)
        except ValueError as exc:  # an unbalanced quote: not a command this test can read
            words = []
            if text.startswith(("bodyschema ", "make ")):
                pytest.fail(f"README.md:{start}: cannot split {text!r} as a shell line: {exc}")
        for k, w in enumerate(words):
            if w in SHELL_BREAKS:
                words = words[:k]
                break
        if words:
            cmds.append(Command(start, text, tuple(words)))
    return cmds


COMMANDS = _commands(README)
BODYSCHEMA = [c for c in COMMANDS if c.argv[0] == "bodyschema"]
MAKE = [c for c in COMMANDS if c.argv[0] == "make"]


def _ids(cmds: list[Command]) -> list[str]:
    return [f"README.md:{c.line}" for c in cmds]


def _parse(argv: list[str]) -> tuple[int | str | None, str]:
    """Parse ``argv`` with the CLI's parser: (the exit code if it exited, else None; what it printed)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        try:
            build_parser().parse_args(argv)
        except SystemExit as exc:
            return exc.code, buf.getvalue()
    return None, buf.getvalue()


def _help(sub: str) -> str:
    code, text = _parse([sub, "--help"])
    assert code == 0, f"bodyschema {sub} --help exited with {code}: {text}"
    return text


def _options(argv: tuple[str, ...]) -> list[str]:
    """The options (``-x``, ``--flag``, ``--flag=value``'s ``--flag``) named in ``argv``."""
    opts = []
    for w in argv:
        if w == "--":
            break
        if re.match(r"-{1,2}[A-Za-z]", w):
            opts.append(w.split("=", 1)[0])
    return opts


def test_readme_has_commands() -> None:
    assert BODYSCHEMA, "README.md: no `bodyschema ...` command found in its fenced code blocks"
    assert MAKE, "README.md: no `make ...` command found in its fenced code blocks"


@pytest.mark.parametrize("cmd", BODYSCHEMA, ids=_ids(BODYSCHEMA))
def test_bodyschema_command_parses(cmd: Command) -> None:
    argv = list(cmd.argv[1:])
    assert argv, f"README.md:{cmd.line}: `{cmd.text}` names no sub-command"
    code, text = _parse(argv)
    assert code is None, (
        f"README.md:{cmd.line}: `{cmd.text}` does not parse with bodyschema.cli.build_parser() "
        f"(exit {code}): {text.strip()}"
    )


@pytest.mark.parametrize("cmd", BODYSCHEMA, ids=_ids(BODYSCHEMA))
def test_bodyschema_options_are_in_help(cmd: Command) -> None:
    sub = cmd.argv[1]
    helptext = _help(sub)
    for opt in _options(cmd.argv[2:]):
        assert re.search(rf"(?<![\w-]){re.escape(opt)}(?![\w-])", helptext), (
            f"README.md:{cmd.line}: `{cmd.text}` names {opt}, which `bodyschema {sub} --help` does not list"
        )


def _make_targets() -> set[str]:
    targets: set[str] = set()
    for line in MAKEFILE.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^([A-Za-z0-9_./$() -]+?)\s*:(?![=:])", line)
        if m and not line.startswith("\t"):
            targets.update(m.group(1).split())
    return targets


@pytest.mark.parametrize("cmd", MAKE, ids=_ids(MAKE))
def test_make_target_exists(cmd: Command) -> None:
    targets = _make_targets()
    named = [w for w in cmd.argv[1:] if not w.startswith("-") and "=" not in w]
    assert named, f"README.md:{cmd.line}: `{cmd.text}` names no target"
    for t in named:
        assert t in targets, f"README.md:{cmd.line}: `{cmd.text}`: the Makefile has no target {t!r}"


def _links(path: Path) -> list[tuple[int, str]]:
    """(line number, target) of every relative Markdown link of ``path`` (no URLs, no bare anchors)."""
    out = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        for target in re.findall(r"\]\(([^)\s]+)\)", line):
            if not re.match(r"[a-z][a-z0-9+.-]*:", target) and not target.startswith("#"):
                out.append((n, target))
    return out


def test_readme_links_to_docs_resolve() -> None:
    links = [(n, t) for n, t in _links(README) if t.startswith(("docs/", "./docs/"))]
    assert links, "README.md links to no file under docs/"
    missing = [f"README.md:{n}: {t}" for n, t in links if not (ROOT / t.split("#", 1)[0]).is_file()]
    assert not missing, "links to files that do not exist:\n" + "\n".join(missing)


def test_docs_links_resolve() -> None:
    missing = []
    for doc in sorted(DOCS.glob("*.md")):
        for n, t in _links(doc):
            if not (doc.parent / t.split("#", 1)[0]).exists():
                missing.append(f"{doc.relative_to(ROOT)}:{n}: {t}")
    assert not missing, "links to files that do not exist:\n" + "\n".join(missing)
