"""Every code block of ``README.md`` and ``docs/*.md`` runs as written (issue 34 item 1).

Each file's blocks run in order, in one fresh working folder per file (holding a copy of
``examples/``, as a checkout does; the ``configs/...``
paths resolve from any directory, as they do for an installed package):

- ``python``: executed, all of a file's blocks in one namespace;
- ``sh``: every command (``\\`` continues a line, ``#`` starts a comment) must be a ``secenv``
  command; it runs through the command line's entry (:func:`secenv.cli.main`) and must exit
  with 0, or with ``N`` where its comment starts with ``exit N``;
- ``yaml`` and ``toml``: parsed; a YAML block under ``<!-- docs-test: file NAME -->`` is
  written to ``NAME`` in the working folder first, for the blocks after it;
- a block under ``<!-- docs-test: slow REASON -->`` (a planner solve of a minute or two)
  runs in :func:`test_slow_blocks_run` (``pytest -m slow``), with the blocks of its file
  before it; without ``-m slow`` it is checked as a block not run is (below);
- a block under ``<!-- docs-test: synopsis -->`` (placeholders such as ``PLAN``, ``[--x N]``)
  and a block under ``<!-- docs-test: skip REASON -->`` (installs, hours of training; the
  reason is listed, :data:`MAX_SKIPS` at most) are not run but checked
  (:func:`test_blocks_not_run_name_what_exists`): every ``secenv`` command and
  ``python -m`` module exists with every ``--option`` the block gives it (and the choices
  shown as ``a|b``), every ``make`` target is in the Makefile, and a pinned ``pip install``
  pins what the Makefile installs.

The Python blocks of ``docs/extending.md`` run in ``tests/test_extending.py`` (which registers
and unregisters their toy planner, attacker and defender), so here they are only parsed.
``docs/results/`` holds records of measurements (benchmark command lines of minutes to hours,
and their printed output), not examples, and is not in scope.
"""

from __future__ import annotations

import ast
import functools
import re
import shlex
import shutil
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
#: at most this many skipped blocks over all files: 3 installs (pip and make: they install
#: packages, then run the 5-minute demo and the 10-minute suite) and 1 training run (two
#: generalist trainings of 8-14 minutes each)
MAX_SKIPS = 4

FENCE = re.compile(r"^(\s*)```(\S*)\s*$")
DIRECTIVE = re.compile(r"^\s*<!-- docs-test: (skip|file|slow|synopsis) ?(.*?) -->\s*$")
EXIT = re.compile(r"#\s*exit (\d+)\b")


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    skip: str | None = None
    file: str | None = None
    slow: str | None = None
    synopsis: bool = False

    @property
    def runs(self) -> bool:
        """Run by :func:`test_blocks_run` (not skipped, not slow, not a synopsis)."""
        return self.skip is None and self.slow is None and not self.synopsis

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
        kind, arg = (d.group(1), d.group(2)) if d else (None, "")
        out.append(
            Block(
                path,
                start + 1,
                lang,
                code,
                skip=arg if kind == "skip" else None,
                file=arg if kind == "file" else None,
                slow=arg if kind == "slow" else None,
                synopsis=kind == "synopsis",
            )
        )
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
        if b.lang == "sh" and b.runs and "secenv scenarios" in b.code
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
        where = f"{block.path.relative_to(ROOT)}:{line}"  # the code keeps the file's lines
        assert argv[0] == "secenv", (
            f"{where}: {shlex.join(argv)} is not a secenv command: run it here or mark the "
            "block <!-- docs-test: skip REASON -->"
        )
        code = main(argv[1:])
        assert code == expected, f"{where}: {shlex.join(argv)} exited with {code}, not {expected}"


def _run_file(path: Path, tmp_path: Path, slow: bool) -> None:
    """Run the blocks of one file in order (``slow``: the slow ones too, and the file stops
    after its last slow block)."""
    rel = str(path.relative_to(ROOT))
    namespace: dict = {"__name__": "__docs__"}
    todo = [b for b in blocks(path) if b.runs or (slow and b.slow is not None)]
    if slow:
        last = max(k for k, b in enumerate(todo) if b.slow is not None)
        todo = todo[: last + 1]
    for b in todo:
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


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_blocks_run(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copytree(ROOT / "examples", tmp_path / "examples")  # as in the checkout
    _run_file(path, tmp_path, slow=False)


SLOW_FILES = [f for f in FILES if any(b.slow is not None for b in blocks(f))]


@pytest.mark.slow
@pytest.mark.parametrize("path", SLOW_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_slow_blocks_run(path, tmp_path, monkeypatch):
    """The blocks marked slow (planner solves of a minute or two each), as written."""
    monkeypatch.chdir(tmp_path)
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    _run_file(path, tmp_path, slow=True)


def test_slow_blocks_say_why():
    slow = [b for b in _all() if b.slow is not None]
    assert SLOW_FILES and slow
    for b in slow:
        print(f"slow {b.where}: {b.slow}")
        assert len(b.slow.split()) >= 3, f"{b.where}: say why the block is slow"


#: an option and the value after it (``a|b``: the choices shown)
OPTION = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)(?:[ =]([\w.-]+(?:\|[\w.-]+)*))?")


def _statements(block: Block) -> list[tuple[str, list[str], str]]:
    """``(program, words, option text)`` of each command of a block not run: a line that does
    not start with ``#`` starts a command (``\\`` continues it); comment lines below it add
    options (a synopsis lists them there, as ``[--x N]``)."""
    out: list[tuple[str, list[str], str]] = []
    pending = ""
    for raw in block.code.splitlines():
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            if out:
                out[-1] = (out[-1][0], out[-1][1], out[-1][2] + " " + line)
            continue
        pending += " " + line
        if line.endswith("\\"):
            pending = pending[:-1]
            continue
        code, _, comment = pending.partition(" #")
        words = [w for w in re.split(r"\s+", code.strip()) if w]
        out.append((words[0], words[1:], code + " " + comment))
        pending = ""
    return out


def _options_of(parser) -> dict[str, object]:
    return {s: a for a in parser._actions for s in a.option_strings}


#: options whose value is a name in a registry of :mod:`secenv.registry` (no argparse choices)
REGISTRY_OPTIONS = {"--planner": "planners", "--defender": "defenders"}


def _check_options(where: str, parser, text: str) -> None:
    from secenv import registry

    known = _options_of(parser)
    for opt, alternatives in OPTION.findall(text):
        assert opt in known, f"{where}: {opt} is not an option (known: {sorted(known)})"
        choices = getattr(known[opt], "choices", None)
        if opt in REGISTRY_OPTIONS:
            choices = getattr(registry, REGISTRY_OPTIONS[opt]).names()
        if alternatives and choices is not None and known[opt].nargs != 0:
            for alt in alternatives.split("|"):
                assert alt in choices, f"{where}: {opt} {alt}: not one of {sorted(choices)}"


def _makefile_targets() -> set[str]:
    text = (ROOT / "Makefile").read_text()
    return set(re.findall(r"^([A-Za-z][\w.-]*):", text, re.M))


@functools.cache
def _subcommands() -> dict:
    from secenv.cli import build_parser

    return build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]


def _check_statement(where: str, program: str, words: list[str], text: str) -> None:
    import importlib.util

    if program == "secenv":
        sub = _subcommands()
        assert words and words[0] in sub, f"{where}: secenv {words[:1]}: no such command"
        parser = sub[words[0]]
        _check_options(where, parser, text)
        if words[0] == "list" and len(words) > 1:  # secenv list [a|b|...]
            (kinds,) = [a.choices for a in parser._actions if a.dest != "help" and a.choices]
            for kind in words[1].strip("[]").split("|"):
                assert kind in kinds, f"{where}: secenv list {kind}: not one of {kinds}"
    elif program == "python" and words[:1] == ["-m"]:
        # the module's options from its source (importing it imports torch: 5 s of CPU)
        spec = importlib.util.find_spec(words[1])
        assert spec is not None and spec.origin, f"{where}: no module {words[1]}"
        tree = ast.parse(Path(spec.origin).read_text())
        known = {
            arg.value
            for node in ast.walk(tree)
            if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "add_argument"
            for arg in node.args
            if isinstance(arg, ast.Constant) and str(arg.value).startswith("--")
        }
        assert known, f"{where}: {words[1]} adds no --options with argparse"
        for opt, _ in OPTION.findall(text):
            assert opt in known, f"{where}: {opt} is not an option (known: {sorted(known)})"
    elif program == "make":
        assert words[0] in _makefile_targets(), f"{where}: make {words[0]}: no such target"
    elif program == "pip":
        assert words[0] == "install", f"{where}: pip {words[0]}"
        makefile = (ROOT / "Makefile").read_text()
        for req in words[1:]:
            if "==" in req:
                assert f"pip install --quiet {req}" in makefile, f"{where}: {req} not the pin"
            elif req.startswith("'.[") or req.startswith(".["):
                extra = req.strip("'").removeprefix(".[").removesuffix("]")
                pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
                extras = pyproject["project"]["optional-dependencies"]
                assert extra in extras, f"{where}: no extra {extra!r} in pyproject.toml"
    else:
        raise AssertionError(f"{where}: {program} {' '.join(words)}: not a command this test knows")


def test_blocks_not_run_name_what_exists():
    """A synopsis or a skipped shell block is not run, but what it names must exist; so is a
    slow block here (it runs under ``-m slow``), and a slow Python block must compile."""
    checked = [b for b in _all() if b.lang == "sh" and not b.runs]
    assert any(b.synopsis for b in checked) and any(b.slow for b in checked)
    for b in checked:
        for program, words, text in _statements(b):
            _check_statement(b.where, program, words, text)
    for b in _all():
        if b.lang == "python" and b.slow is not None:
            compile(b.code, str(b.path), "exec", ast.PyCF_ONLY_AST)


def test_the_check_of_blocks_not_run_can_fail():
    probe = ROOT / "tests" / "_docs_probe.md"
    for code, wrong in [
        ("secenv audit PLAN [--jsn report.json]\n", "--jsn is not an option"),
        ("secenv evaluate PLAN\n    # [--backend process|thread]\n", "thread: not one of"),
        ("secenv lst\n", "no such command"),
        ("secenv plan SCENARIO --planner amdm -o plan.json\n", "amdm: not one of"),
        ("secenv list [planners|robots]\n", "robots: not one of"),
        ("make deploy\n", "no such target"),
        ("pip install torch==1.0\n", "not the pin"),
        ("python -m baselines.attackers.generalist --seeds 2\n", "--seeds is not an option"),
    ]:
        block = Block(probe, 1, "sh", code, synopsis=True)
        with pytest.raises(AssertionError, match=wrong):
            for program, words, text in _statements(block):
                _check_statement(block.where, program, words, text)


def test_extending_runs_elsewhere():
    """The file whose Python blocks run in another test is read by that test."""
    for doc, test in PYTHON_ELSEWHERE.items():
        assert doc in (ROOT / test).read_text().replace('" / "', "/")


def test_the_command_parser():
    text = "x\n```sh\nsecenv a b   # exit 1: why\nsecenv c \\\n  --d e    # the rest\n\n```\n"
    path = ROOT / "tests" / "_docs_probe.md"
    block = Block(path, 2, "sh", text.split("```sh\n")[1].split("```")[0])
    assert commands(block) == [(["secenv", "a", "b"], 1, 1), (["secenv", "c", "--d", "e"], 0, 2)]
