"""Every code block of ``README.md`` and ``docs/*.md`` runs as written (issue 34 item 1).

Each file's blocks run in order, in one fresh empty working folder per file (the ``configs/...``
paths resolve from any directory, as they do for an installed package):

- ``python``: executed, all of a file's blocks in one namespace;
- ``sh``: every command (``\\`` continues a line, ``#`` starts a comment) must be a ``secenv``
  command; it runs through the command line's entry (:func:`secenv.cli.main`) and must exit
  with 0, or with ``N`` where its comment starts with ``exit N``;
- ``yaml`` and ``toml``: parsed; a YAML block under ``<!-- docs-test: file NAME -->`` is
  written to ``NAME`` in the working folder first, for the blocks after it;
- a block under ``<!-- docs-test: skip REASON -->`` is not run, and the reason is listed
  (:data:`MAX_SKIPS` at most, see :func:`test_skips_are_few_and_give_a_reason`).

The Python blocks of ``docs/extending.md`` run in ``tests/test_extending.py`` (which registers
and unregisters their toy planner, attacker and defender), so here they are only parsed.
``docs/results/`` holds records of measurements (benchmark command lines of minutes to hours,
and their printed output), not examples, and is not in scope.
"""

from __future__ import annotations

import ast
import re
import shlex
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from tests.conftest import ROOT

FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: files whose Python blocks another test executes (here they are parsed only)
PYTHON_ELSEWHERE = {"docs/extending.md": "tests/test_extending.py"}
LANGS = {"python", "sh", "yaml", "toml"}
#: at most this many skipped blocks over all files: 3 installs, 1 synopsis, 1 training run and
#: 4 planner solves of 5-100 s (ADMM, flow, synthesis, the README's), each run by tests/planners
MAX_SKIPS = 9

FENCE = re.compile(r"^(\s*)```(\S*)\s*$")
DIRECTIVE = re.compile(r"^\s*<!-- docs-test: (skip|file) (.+?) -->\s*$")
EXIT = re.compile(r"#\s*exit (\d+)\b")


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    skip: str | None = None
    file: str | None = None

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown file, with the directive on the line above each."""
    lines = path.read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang, start = m.group(1), m.group(2), i
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        assert j < len(lines), f"{path.relative_to(ROOT)}:{start + 1}: unclosed code block"
        body = [ln[len(indent) :] if ln.startswith(indent) else ln for ln in lines[start + 1 : j]]
        # padded with blank lines so that a traceback gives the line of the document
        code = "\n" * (start + 1) + "\n".join(body) + "\n"
        above = next((ln for ln in reversed(lines[:start]) if ln.strip()), "")
        d = DIRECTIVE.match(above)
        skip = d.group(2) if d and d.group(1) == "skip" else None
        name = d.group(2) if d and d.group(1) == "file" else None
        out.append(Block(path, start + 1, lang, code, skip, name))
        i = j + 1
    return out


def commands(block: Block) -> list[tuple[list[str], int, int]]:
    """``(argv, expected exit code, line)`` of every command of a shell block."""
    out: list[tuple[list[str], int, int]] = []
    pending, first, expected = "", 0, 0
    for n, raw in enumerate(block.code.splitlines(), 1):
        if not raw.strip() and not pending:
            continue
        m = EXIT.search(raw)
        if m and (not pending or expected == 0):
            expected = int(m.group(1))
        pending, first = pending + " " + raw, first or n
        if raw.rstrip().endswith("\\"):
            pending = pending.rstrip()[:-1]
            continue
        argv = shlex.split(pending, comments=True)
        if argv:
            out.append((argv, expected, first))
        pending, first, expected = "", 0, 0
    return out


def readme_cli_block() -> Block:
    """The README's command-line block (the runnable one, starting with ``secenv scenarios``),
    which the wheel test also runs from outside the checkout."""
    (block,) = [
        b
        for b in blocks(ROOT / "README.md")
        if b.lang == "sh" and b.skip is None and "secenv scenarios" in b.code
    ]
    return block


#: runs ``(argv, expected exit code)`` pairs (JSON in ``sys.argv[1]``) through the command
#: line's entry in one process; prints ``ran [argv, want, code, seconds]`` per command
CLI_SCRIPT = """
import json, sys, time
from secenv.cli import main

if __name__ == "__main__":
    for argv, want in json.loads(sys.argv[1]):
        t = time.perf_counter()
        code = main(argv)
        print("ran", json.dumps([argv, want, code, round(time.perf_counter() - t, 2)]), flush=True)
"""


def _all() -> list[Block]:
    return [b for f in FILES for b in blocks(f)]


def test_every_block_is_of_a_known_kind():
    found = _all()
    assert len(found) >= 15
    bad = [f"{b.where}: {b.lang or '(no language)'}" for b in found if b.lang not in LANGS]
    assert not bad, f"blocks the test cannot run (label them {sorted(LANGS)}): {bad}"
    for b in found:
        if b.file is not None:
            assert b.lang == "yaml", f"{b.where}: only a YAML block can be written to a file"


def test_skips_are_few_and_give_a_reason():
    skipped = [b for b in _all() if b.skip is not None]
    for b in skipped:
        print(f"skipped {b.where}: {b.skip}")
        assert len(b.skip.split()) >= 3, f"{b.where}: say why the block is not run"
    assert len(skipped) <= MAX_SKIPS, [b.where for b in skipped]


def test_the_readme_first_screen():
    """Within the first 40 lines: what secenv is, a figure, install, an env loop that runs."""
    head = "\n".join((ROOT / "README.md").read_text().splitlines()[:40])
    assert re.search(r"!\[[^\]]+\]\((docs/[^)]+\.png)\)", head)
    figure = re.search(r"!\[[^\]]+\]\((docs/[^)]+\.png)\)", head)
    assert figure is not None and (ROOT / figure.group(1)).exists()
    for needed in ("make demo", "make test", "pip install torch==2.13.0", "pip install -e"):
        assert needed in head, needed
    loop = [b for b in blocks(ROOT / "README.md") if b.lang == "python" and b.line <= 40]
    assert len(loop) == 1 and loop[0].skip is None
    code = loop[0].code.strip()
    assert "env.step(" in code and len(code.splitlines()) <= 12
    assert loop[0].line + len(code.splitlines()) + 1 <= 40  # the block closes within the screen


def test_links_to_files_resolve():
    """Relative links of README and docs name files that exist."""
    bad = []
    for f in FILES:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", f.read_text()):
            if "://" not in target and not (f.parent / target).exists():
                bad.append(f"{f.relative_to(ROOT)}: {target}")
    assert not bad, bad


def _run_shell(block: Block) -> None:
    from secenv.cli import main

    cmds = commands(block)
    assert cmds, f"{block.where}: a shell block without a command"
    for argv, expected, line in cmds:
        where = f"{block.path.relative_to(ROOT)}:{block.line + line}"
        assert argv[0] == "secenv", (
            f"{where}: {shlex.join(argv)} is not a secenv command: run it here or mark the "
            "block <!-- docs-test: skip REASON -->"
        )
        code = main(argv[1:])
        assert code == expected, f"{where}: {shlex.join(argv)} exited with {code}, not {expected}"


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_blocks_run(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rel = str(path.relative_to(ROOT))
    namespace: dict = {"__name__": "__docs__"}
    for b in blocks(path):
        if b.skip is not None:
            continue
        if b.lang == "python":
            tree = compile(b.code, str(path), "exec", ast.PyCF_ONLY_AST)
            if rel not in PYTHON_ELSEWHERE:
                exec(compile(tree, str(path), "exec"), namespace)
        elif b.lang == "sh":
            _run_shell(b)
        elif b.lang == "yaml":
            data = yaml.safe_load(b.code)
            if b.file is not None:
                assert isinstance(data, dict), f"{b.where}: not a mapping"
                (tmp_path / b.file).write_text(b.code.lstrip("\n"))
        elif b.lang == "toml":
            tomllib.loads(b.code)


def test_extending_runs_elsewhere():
    """The file whose Python blocks run in another test is read by that test."""
    for doc, test in PYTHON_ELSEWHERE.items():
        assert doc in (ROOT / test).read_text().replace('" / "', "/")


def test_the_command_parser():
    text = "x\n```sh\nsecenv a b   # exit 1: why\nsecenv c \\\n  --d e    # the rest\n\n```\n"
    path = ROOT / "tests" / "_docs_probe.md"
    block = Block(path, 2, "sh", text.split("```sh\n")[1].split("```")[0])
    assert commands(block) == [(["secenv", "a", "b"], 1, 1), (["secenv", "c", "--d", "e"], 0, 2)]
