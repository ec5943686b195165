"""Input files: bounded, strict reading of the files secenv is given (scenarios, plans, suites,
training configs).

Every input file is read by :func:`read_input`: a regular file only (never a FIFO or a
device), at most :data:`MAX_INPUT_BYTES`, UTF-8. YAML is parsed by :func:`load_yaml`:
duplicate keys are errors, numbers are read the YAML 1.2 way (``1:00`` is a string, not 60),
and the values, their expansion through aliases and their nesting are bounded
(:data:`MAX_YAML_NODES` while parsing, :data:`MAX_INPUT_NODES`, :data:`MAX_INPUT_DEPTH`);
:func:`check_nesting` and :func:`check_digits` refuse, before any parser sees the text,
what would overflow a recursive parser or Python's integer conversion. Each takes the error
class to raise (the caller's: ``ScenarioError``, ``PlanError``, ``ConfigError``), and every
message names the file. What a scenario or a plan may hold (robots, vertices, events) is
bounded where it is modelled (:mod:`secenv.scenario`, :mod:`secenv.plan`).
"""

from __future__ import annotations

import contextlib
import gc
import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from secenv.errors import InputError

#: Largest input file read (bytes): scenarios and plans are kilobytes; a bigger file is a
#: mistake or an attack, refused before it is parsed.
MAX_INPUT_BYTES = 16 * 2**20
#: Most YAML/JSON values a document may expand to, aliases counted once per use (an
#: "alias bomb" of a kilobyte expands to billions).
MAX_INPUT_NODES = 1_000_000
#: Most values (scalars, lists and mappings, each alias once) a YAML document may hold,
#: counted while it is parsed: the parse stops there. Scenarios and configs hold hundreds,
#: a hand-written plan thousands; a larger plan is a JSON file (``Plan.save``). (A 9.7 MB
#: YAML list took 31.7 s to parse before the size of its result was refused; the parse of
#: 100,000 values takes a second or two, with libyaml.)
MAX_YAML_NODES = 100_000
#: Deepest nesting of lists and mappings accepted.
MAX_INPUT_DEPTH = 64
#: Most digits in a row in an input file: Python refuses to read an integer of more (its
#: int-conversion limit, 4,300), which ended in a traceback; checked before parsing.
MAX_INPUT_DIGITS = 4_300


def _file_kind(mode: int) -> str | None:
    """What a file that is not a regular file is (``None`` for a regular file)."""
    for test, kind in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    ):
        if test(mode):
            return kind
    return None if stat.S_ISREG(mode) else "a special file"


def read_input(path: str | Path, error: type[Exception], what: str = "file") -> str:
    """The text of an input file, refused with ``error`` (one line, naming the file) when it
    cannot be read, is not a regular file (a folder, FIFO, socket or device: ``/dev/zero``
    never ends, a FIFO with no writer never opens), is larger than :data:`MAX_INPUT_BYTES`
    or is not UTF-8 text.

    The file is checked with ``stat`` before it is opened (a device or socket is never
    opened), opened non-blocking (a FIFO put in its place meanwhile cannot block), checked
    again on the open descriptor, and read for at most the limit plus one byte, whatever its
    size claims."""
    path = Path(path)
    limit = MAX_INPUT_BYTES

    def too_large(size: str) -> Exception:
        cap = f"{limit:,} bytes" + (f" ({limit / 2**20:g} MiB)" if limit >= 2**20 else "")
        return error(f"{path}: {size}, larger than the limit of {cap} for a {what}")

    try:
        kind = _file_kind(os.stat(path).st_mode)
        if kind is not None:
            raise error(f"{path} is {kind}, not a regular file: give a {what}")
        flags = (
            os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
        )
        fd = os.open(path, flags)
        try:
            st = os.fstat(fd)
            kind = _file_kind(st.st_mode)
            if kind is not None:
                raise error(f"{path} is {kind}, not a regular file: give a {what}")
            if st.st_size > limit:
                raise too_large(f"{st.st_size:,} bytes")
            chunks, total = [], 0
            while total <= limit:
                chunk = os.read(fd, min(limit + 1 - total, 2**20))
                if not chunk:
                    break
                chunks.append(chunk)
                total += len(chunk)
            if total > limit:  # it grew while read, or its size lied
                raise too_large("more than the limit read")
        finally:
            os.close(fd)
        data = b"".join(chunks)
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: not UTF-8 text (a binary file, or another encoding?): byte "
            f"0x{data[exc.start]:02x} at offset {exc.start}"
        ) from None


class _Bound(Exception):
    """A YAML document past :data:`MAX_YAML_NODES` values or :data:`MAX_INPUT_DEPTH` levels,
    found while it is parsed (``what``: the limit, for the message)."""

    def __init__(self, what: str, line: int) -> None:
        super().__init__(what)
        self.what, self.line = what, line


#: libyaml's parser where PyYAML has it (its wheels do), else PyYAML's own (5 to 10 times
#: slower): the node counts and the constructors are the same
_BaseLoader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _StrictLoader(_BaseLoader):
    """SafeLoader that rejects duplicate mapping keys (PyYAML silently keeps the last one) and
    reads integers and floats the YAML 1.2 way: no base-60 (``1:00`` is a string, not 60).

    Its values and their nesting are counted as they are parsed (each node descends once),
    so a document past :data:`MAX_YAML_NODES` values or :data:`MAX_INPUT_DEPTH` levels stops
    there (:class:`_Bound`) instead of being parsed whole first."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._nodes = 0
        self._level = 0

    def descend_resolver(self, current_node: Any, current_index: Any) -> None:
        self._nodes += 1
        self._level += 1
        if self._nodes > MAX_YAML_NODES or self._level > MAX_INPUT_DEPTH:
            mark = getattr(current_node, "start_mark", None)  # of the list or mapping
            line = mark.line + 1 if mark is not None else 0
            if self._nodes > MAX_YAML_NODES:
                raise _Bound(f"more than {MAX_YAML_NODES:,} values", line)
            raise _Bound(f"nested deeper than {MAX_INPUT_DEPTH} levels", line)
        super().descend_resolver(current_node, current_index)

    def ascend_resolver(self) -> None:
        self._level -= 1
        super().ascend_resolver()


# YAML 1.1's implicit int and float resolvers, minus their sexagesimal alternatives
_StrictLoader.yaml_implicit_resolvers = {
    k: [
        (tag, rx)
        for tag, rx in v
        if tag not in ("tag:yaml.org,2002:int", "tag:yaml.org,2002:float")
    ]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:int",
    re.compile(
        r"""^(?:[-+]?0b[0-1_]+
        |[-+]?0[0-7_]+
        |[-+]?(?:0|[1-9][0-9_]*)
        |[-+]?0x[0-9a-fA-F_]+)$""",
        re.X,
    ),
    list("-+0123456789"),
)
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _expanded_size(node: yaml.Node, limit: int) -> int:
    """Values the node graph expands to (aliases once per use), stopping past ``limit``."""
    memo: dict[int, int] = {}
    order: list[yaml.Node] = []
    stack, seen = [node], set()
    while stack:  # post-order without recursion
        n = stack.pop()
        if id(n) in seen:
            continue
        seen.add(id(n))
        order.append(n)
        if isinstance(n, yaml.SequenceNode):
            stack.extend(n.value)
        elif isinstance(n, yaml.MappingNode):
            stack.extend(x for kv in n.value for x in kv)
    for n in reversed(order):
        if isinstance(n, yaml.SequenceNode):
            total = 1 + sum(memo.get(id(c), 1) for c in n.value)
        elif isinstance(n, yaml.MappingNode):
            total = 1 + sum(memo.get(id(c), 1) for kv in n.value for c in kv)
        else:
            total = 1
        memo[id(n)] = min(total, limit + 1)
    return memo[id(node)]


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    out: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if not isinstance(key, (str, int, float, bool)) and key is not None:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found a {type(key).__name__} as a key (keys are names or numbers)",
                key_node.start_mark,
            )
        if key in out:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found duplicate key {key!r}",
                key_node.start_mark,
            )
        out[key] = loader.construct_object(value_node, deep=deep)
    return out


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(path: str | Path, error: type[Exception] = InputError) -> Any:
    """Parse a YAML file strictly (duplicate keys rejected; size, values, expansion and
    nesting bounded: :data:`MAX_INPUT_BYTES`, :data:`MAX_YAML_NODES` (while parsing),
    :data:`MAX_INPUT_NODES`, :data:`MAX_INPUT_DEPTH`); errors are ``error`` (one line
    naming the file, with line and column)."""
    path = Path(path)
    text = read_input(path, error, "YAML file")
    check_nesting(text, path, error)
    check_digits(text, path, error)
    loader = None
    try:
        loader = _StrictLoader(text)
        with no_gc():
            node = loader.get_single_node()
        if node is None:
            return None
        if _depth(node) > MAX_INPUT_DEPTH:
            raise error(f"{path}: nested deeper than {MAX_INPUT_DEPTH} levels")
        if _expanded_size(node, MAX_INPUT_NODES) > MAX_INPUT_NODES:
            raise error(
                f"{path}: expands to more than {MAX_INPUT_NODES:,} values (YAML aliases "
                "'*name' reused too often?)"
            )
        with no_gc():
            return loader.construct_document(node)
    except _Bound as exc:
        at = f" (in the list or mapping of line {exc.line:,})" if exc.line else ""
        hint = " (a large plan is a JSON file)" if exc.what.startswith("more") else ""
        raise error(f"{path}: {exc.what}{at}, the limit of a YAML file{hint}") from None
    except yaml.YAMLError as exc:
        raise error(f"{path}: malformed YAML: {exc}{_snippet(exc, text)}") from None
    except RecursionError:
        raise error(f"{path}: nested deeper than {MAX_INPUT_DEPTH} levels") from None
    finally:
        if loader is not None:
            loader.dispose()


#: per byte: 1 for a digit or ``_``, else 0 (:func:`check_digits`)
_DIGIT_OR_UNDERSCORE = np.zeros(256, dtype=np.int8)
_DIGIT_OR_UNDERSCORE[[*range(0x30, 0x3A), 0x5F]] = 1
#: per byte: +1 for ``[`` and ``{``, -1 for ``]`` and ``}`` (:func:`check_nesting`)
_BRACKET_STEP = np.zeros(256, dtype=np.int8)
_BRACKET_STEP[[0x5B, 0x7B]] = 1
_BRACKET_STEP[[0x5D, 0x7D]] = -1


def _snippet(exc: yaml.YAMLError, text: str) -> str:
    """The lines a YAML error points at (where it was, what was found), each with a caret
    under its column, where the error does not show them itself (libyaml's marks hold no
    text; PyYAML's own parser shows them)."""
    out, seen = "", set()
    for mark in (getattr(exc, "context_mark", None), getattr(exc, "problem_mark", None)):
        if mark is None or getattr(mark, "buffer", None) is not None:
            continue
        if (mark.line, mark.column) in seen:
            continue
        seen.add((mark.line, mark.column))
        start = 0
        for _ in range(mark.line):  # the start of its line, without splitting the text
            start = text.find("\n", start) + 1
            if start == 0:
                break
        else:
            end = text.find("\n", start)
            line = text[start : end if end >= 0 else len(text)]
            lo = max(0, mark.column - 40)
            out += f"\n    {line[lo : lo + 80]}\n    {' ' * (mark.column - lo)}^"
    return out


@contextlib.contextmanager
def no_gc() -> Iterator[None]:
    """Python's cyclic garbage collector paused for the block: parsing makes millions of
    lists and dicts and no cycles, and each collection it set off walked all of them again
    (half the time of a 16 MiB JSON file)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def check_digits(text: str, path: str | Path, error: type[Exception]) -> None:
    """Refuse a number of more than :data:`MAX_INPUT_DIGITS` digits (in a row) before a
    parser sees it; the message gives its line. Linear in the text: a run is tried once, at
    its first digit, and only when a window of that many digits or underscores exists."""
    b = np.frombuffer(text.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    run = MAX_INPUT_DIGITS + 1
    if b.size < run:
        return
    counts = np.cumsum(_DIGIT_OR_UNDERSCORE[b], dtype=np.int32)
    if counts[run - 1] < run and not np.any(counts[run:] - counts[:-run] == run):
        return  # no run that long: the common case, in a tenth of a second for 16 MiB
    # digits in a row, YAML's underscores between them allowed (``1_000`` is an integer there)
    m = re.search(rf"(?<![0-9_])[0-9](?:_*[0-9]){{{MAX_INPUT_DIGITS}}}", text)
    if m is not None:
        end = m.end()
        while end < len(text) and (text[end].isdigit() or text[end] == "_"):
            end += 1
        digits = sum(c.isdigit() for c in text[m.start() : end])
        line = text.count("\n", 0, m.start()) + 1
        raise error(
            f"{path}: line {line}: a number of {digits:,} digits, more than the limit "
            f"of {MAX_INPUT_DIGITS:,}"
        )


def check_nesting(text: str, path: str | Path, error: type[Exception]) -> None:
    """Refuse text nested deeper than :data:`MAX_INPUT_DEPTH` in ``[``/``{`` (JSON, YAML flow
    style), before a recursive parser sees it. Brackets inside strings count too: an
    over-estimate, which only matters for files no one writes."""
    b = np.frombuffer(text.encode("utf-8", "surrogatepass"), dtype=np.uint8)
    if int(np.cumsum(_BRACKET_STEP[b], dtype=np.int32).max(initial=0)) > MAX_INPUT_DEPTH:
        raise error(f"{path}: nested deeper than {MAX_INPUT_DEPTH} levels")


def _depth(node: yaml.Node) -> int:
    """Nesting depth of a composed node graph (aliases followed once)."""
    best, stack, seen = 0, [(node, 1)], set()
    while stack:
        n, d = stack.pop()
        if id(n) in seen:
            continue
        seen.add(id(n))
        best = max(best, d)
        if best > MAX_INPUT_DEPTH:
            return best
        if isinstance(n, yaml.SequenceNode):
            stack.extend((c, d + 1) for c in n.value)
        elif isinstance(n, yaml.MappingNode):
            stack.extend((c, d + 1) for kv in n.value for c in kv)
    return best


def exists(path: Path) -> bool:
    """``path.exists()``, false for a name the system cannot even look up (too long, say):
    reading it then reports the cause, as an input error."""
    try:
        return path.exists()
    except OSError:
        return False
