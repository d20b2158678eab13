"""The commands of a LAMMPS input script as granel's own reader sees them, without LAMMPS.

:func:`read_commands` follows LAMMPS's parsing rules where they can be followed without running the
script: comments (``#`` outside quotes), ``&`` continuations, variables ``$x``, ``${name}`` and
immediate ``$(expression)`` outside quotes, with the styles ``index`` (the first definition, or the
command line's ``-var``, wins), ``string`` and ``equal`` (redefinable: the last definition wins),
``loop``/``world``/``universe``/``uloop`` (their first value), and ``variable NAME delete``. It does not
follow what needs LAMMPS to run: ``include``, ``if``, ``jump``/``label`` loops and ``next``, ``shell``,
``python``, variables read from files or the environment, expressions of the simulation's state. Each
such command is kept in :attr:`Commands.unfollowed` with its line, so the import says what it could not
see.

Substitution is linear in the length of what it writes, and a line that grows past :data:`MAX_LINE`
characters is refused (variables that each double the last would otherwise fill the memory).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from ...errors import InputError
from .lammps_expression import evaluate

__all__ = ["ScriptError", "Command", "Commands", "read_commands", "logical_lines", "strip_comment", "split_words",
           "commands_outside", "MAX_LINE", "MAX_SCRIPT"]

#: characters of one command after variable substitution
MAX_LINE = 1_000_000
#: variable substitutions in one command
MAX_EXPANSIONS = 100_000
#: bytes of an input script granel reads
MAX_SCRIPT = 50_000_000

#: commands that need LAMMPS to follow them: granel's reader notes them and goes on
UNFOLLOWED = ("include", "if", "jump", "label", "next", "shell", "python", "quit")


class ScriptError(InputError):
    """The input script does not say what granel needs; the message names the line and the fix."""


@dataclass(frozen=True)
class Command:
    """One command as executed: its words (variables substituted), the script line it came from (None
    where LAMMPS ran it from an ``include`` file or granel could not place it), and the messages LAMMPS
    printed right after it (``Lattice spacing in x,y,z = ...``)."""

    line: int | None
    words: tuple[str, ...]
    info: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return self.words[0]

    def where(self, path: Path) -> str:
        if self.line is not None:
            return f"{path}: line {self.line}"
        text = " ".join(self.words)
        return f"{path}: `{text[:80]}{'...' if len(text) > 80 else ''}` (a command LAMMPS ran from an include or loop)"

    def at(self) -> str:
        """``line N`` or the command itself, for notes."""
        return f"line {self.line}" if self.line is not None else f"`{' '.join(self.words)[:60]}`"


@dataclass
class Commands:
    """What granel's reader read: the commands, the variables' final values, the variables used but
    never defined (name -> first line), and the commands it could not follow ((line, what))."""

    commands: list[Command]
    variables: dict[str, str] = field(default_factory=dict)
    unresolved: dict[str, int] = field(default_factory=dict)
    unfollowed: list[tuple[int, str]] = field(default_factory=list)


def strip_comment(line: str) -> str:
    """``line`` without its comment (a ``#`` outside quotes starts one)."""
    quote = None
    k, n = 0, len(line)
    while k < n:
        if line.startswith('"""', k):
            quote = None if quote == '"""' else ('"""' if quote is None else quote)
            k += 3
            continue
        ch = line[k]
        if ch in "\"'" and quote in (None, ch):
            quote = None if quote == ch else ch
        elif ch == "#" and quote is None:
            return line[:k]
        k += 1
    return line


def logical_lines(text: str) -> list[tuple[int, str]]:
    """(first line number, text) of each command: comments removed, ``&`` continuations joined."""
    out, pending, start = [], [], 0
    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = strip_comment(raw).rstrip()
        if not pending:
            start = number
        if stripped.endswith("&"):
            pending.append(stripped[:-1] + " ")
            continue
        whole = ("".join(pending) + stripped).strip()
        pending = []
        if whole:
            out.append((start, whole))
    if pending and "".join(pending).strip():
        out.append((start, "".join(pending).strip()))
    return out


_WORD = re.compile(r'"""(.*?)"""(?=\s|$)|"([^"]*)"(?=\s|$)|\'([^\']*)\'(?=\s|$)|(\S+)', re.DOTALL)


def split_words(text: str) -> tuple[str, ...]:
    """The words of a command, as LAMMPS splits them: at white space, a word that starts with a quote
    (single, double or triple) running to its closing quote, the quotes removed; linear in the length."""
    return tuple(next(g for g in m.groups() if g is not None) for m in _WORD.finditer(text))


def has_unquoted_dollar(text: str) -> bool:
    """Whether ``text`` holds a ``$`` outside quotes (LAMMPS substitutes only those)."""
    quote = None
    for ch in text:
        if ch in "\"'" and quote in (None, ch):
            quote = None if quote == ch else ch
        elif ch == "$" and quote is None:
            return True
    return False


_SPECIAL = re.compile(r"[$\"']")


class _Substitution:
    """LAMMPS's variable substitution on one line, linear in what it writes."""

    def __init__(self, values: dict[str, str], numbers: dict[str, str], unresolved: dict[str, int]):
        self.values, self.numbers, self.unresolved = values, numbers, unresolved

    def __call__(self, line_number: int, text: str) -> tuple[str, list[str]]:
        """The line with its variables substituted (a substituted value is scanned again, as LAMMPS
        does), and what could not be substituted (in words)."""
        out: list[str] = []
        size, expansions = 0, 0
        problems: list[str] = []
        stack = [[text, 0, None]]  # segments being scanned: text, position, open quote
        while stack:
            segment = stack[-1]
            text, k, quote = segment
            n = len(text)
            if k >= n:
                stack.pop()
                continue
            m = _SPECIAL.search(text, k)
            stop = m.start() if m else n
            if stop > k:  # a run of plain characters, copied at once
                out.append(text[k:stop])
                size += stop - k
                segment[1] = k = stop
                if size > MAX_LINE:
                    raise ScriptError(_too_long(line_number))
                continue
            ch = text[k]
            if ch in "\"'" and quote in (None, ch):
                segment[2] = None if quote == ch else ch
            if ch != "$" or segment[2] is not None or k + 1 >= n:
                out.append(ch)
                size += 1
                segment[1] = k + 1
                continue
            nxt = text[k + 1]
            rescan = True
            if nxt == "{":
                end = text.find("}", k + 2)
                if end < 0:
                    out.append(text[k:])
                    segment[1] = n
                    continue
                name, segment[1] = text[k + 2:end], end + 1
                piece = self._variable(name, line_number, "${" + name + "}", problems)
            elif nxt == "(":
                depth, end = 0, k + 1
                while end < n:
                    depth += {"(": 1, ")": -1}.get(text[end], 0)
                    if depth == 0:
                        break
                    end += 1
                body, segment[1] = text[k + 2:end], end + 1
                expr, _, fmt = body.partition(":")
                value = evaluate(expr, self.numbers)
                rescan = False
                if value is None:
                    problems.append(f"$({body}) is not an expression of numbers granel can evaluate")
                    piece = "$(" + body + ")"
                else:
                    piece = _format(value, fmt or "%.20g")
            else:
                name, segment[1] = nxt, k + 2
                piece = self._variable(name, line_number, "$" + name, problems)
            expansions += 1
            if expansions > MAX_EXPANSIONS:
                raise ScriptError(f"line {line_number}: more than {MAX_EXPANSIONS:,} variable substitutions in one "
                                  "command (a variable that names itself?); correct the variables")
            if rescan and "$" in piece and piece not in ("${" + name + "}", "$" + name):
                stack.append([piece, 0, None])
                continue
            out.append(piece)
            size += len(piece)
            if size > MAX_LINE:
                raise ScriptError(_too_long(line_number))
        return "".join(out), problems

    def _variable(self, name: str, line_number: int, as_written: str, problems: list[str]) -> str:
        if name in self.values:
            return self.values[name]
        self.unresolved.setdefault(name, line_number)
        problems.append(f"variable {name} is not defined in the script")
        return as_written


def _too_long(line_number: int) -> str:
    return (f"line {line_number}: variable substitution makes this command longer than {MAX_LINE:,} characters "
            "(variables that repeat each other?); shorten the variables, or give the columns with --columns and the "
            "time step with --dt")


def _format(value: float, fmt: str) -> str:
    try:
        return fmt % value
    except (TypeError, ValueError):
        return f"{value:.20g}"


def read_commands(path: Path, variables: dict[str, str] | None = None) -> Commands:
    """The commands of the LAMMPS input ``path`` as granel's reader sees them (module docstring);
    ``variables``, as ``lmp -var NAME VALUE`` gives them, take precedence over the script's."""
    path = Path(path)
    if not path.is_file():
        raise ScriptError(f"--input {path}: no such file")
    if path.stat().st_size > MAX_SCRIPT:
        raise ScriptError(f"--input {path}: {path.stat().st_size:,} bytes; an input script is text of at most "
                          f"{MAX_SCRIPT:,} bytes here: is it the script?")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ScriptError(f"--input {path}: not a text file (a LAMMPS input script is text)") from None
    given = {k: str(v) for k, v in (variables or {}).items()}
    values, numbers = dict(given), {k: v for k, v in given.items() if evaluate(v) is not None}
    unresolved: dict[str, int] = {}
    unfollowed: list[tuple[int, str]] = []
    substitute = _Substitution(values, numbers, unresolved)
    commands = []
    for number, raw in logical_lines(text):
        substituted, problems = substitute(number, raw)
        for p in problems:
            unfollowed.append((number, p))
        words = split_words(substituted)
        if not words:
            continue
        if words[0] == "variable" and len(words) >= 3:
            _define(words, number, given, values, numbers, unfollowed)
        elif words[0] == "clear":
            pass
        elif words[0] in UNFOLLOWED:
            unfollowed.append((number, f"{words[0]} ({' '.join(words)[:60]})"))
        commands.append(Command(number, words))
    return Commands(commands, values, unresolved, unfollowed)


#: commands that act outside LAMMPS: a script holding one is not run through LAMMPS
OUTSIDE = ("shell", "python")


def commands_outside(path: Path, depth: int = 0, seen: set | None = None) -> list[str]:
    """Where ``path``, or a file it includes by a literal name (relative to ``path``'s folder, as a user
    runs LAMMPS there; 8 levels deep at most), runs ``shell`` or ``python``: ``FILE: line N`` each."""
    seen = set() if seen is None else seen
    path = Path(path)
    try:
        key = path.resolve()
        if key in seen or depth > 8 or not path.is_file() or path.stat().st_size > MAX_SCRIPT:
            return []
        seen.add(key)
        lines = logical_lines(path.read_text())
    except (OSError, UnicodeDecodeError):
        return []
    found = []
    for number, text in lines:
        words = split_words(text)
        if not words:
            continue
        if words[0] in OUTSIDE:
            found.append(f"{path.name}: line {number}")
        elif words[0] == "include" and len(words) > 1 and "$" not in words[1]:
            found += commands_outside(path.parent / words[1], depth + 1, seen)
    return found


def _define(words, number, given, values, numbers, unfollowed) -> None:
    """A ``variable`` command: its value, as far as it is known without running LAMMPS."""
    name, style, args = words[1], words[2], list(words[3:])
    if name in given:
        return
    if style == "delete":
        values.pop(name, None)
        numbers.pop(name, None)
        return
    if style in ("index", "string", "loop", "world", "universe", "uloop"):
        if not args:
            return
        if style in ("index", "loop", "world", "universe", "uloop") and name in values:
            return  # LAMMPS ignores the redefinition of these styles
        if style == "loop":
            first = args[0] if len(args) >= 2 and args[1] != "pad" else "1"
            unfollowed.append((number, f"loop variable {name}: only its first value ({first}) is read"))
        else:
            first = args[0]
            if style != "string" and len(args) > 1:
                unfollowed.append((number, f"{style} variable {name}: only its first value ({first}) is read"))
        values[name] = first
        if evaluate(first) is not None:
            numbers[name] = first
        else:
            numbers.pop(name, None)
    elif style == "equal":
        expr = " ".join(args)
        value = evaluate(expr, numbers)
        if value is None:
            unfollowed.append((number, f"equal variable {name} = {expr[:60]} is not an expression of numbers "
                                       "granel can evaluate"))
            values.pop(name, None)
            numbers.pop(name, None)
            return
        values[name] = numbers[name] = f"{value:.15g}"
    else:
        unfollowed.append((number, f"{style} variable {name}: its value needs LAMMPS"))
