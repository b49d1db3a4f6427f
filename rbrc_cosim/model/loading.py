"""Reading a problem: a built-in name (a TOML file shipped in :mod:`rbrc_cosim.examples`)
or a TOML file, parsed into a validated :class:`~rbrc_cosim.model.problem.Problem`, with
the values it marks ``# ASSUMED`` named."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from rbrc_cosim.errors import ProblemError
from rbrc_cosim.io.text import read_text, regular_input
from rbrc_cosim.model.problem import Problem
from rbrc_cosim.model.derivation import derive

# Built-in variants: a shipped problem with one table added after a line of it.
VARIANTS = {"four-storey-hysteretic": ("four-storey", "damping_per_mass = ", "hysteresis.toml")}


def builtin_names() -> list[str]:
    files = resources.files("rbrc_cosim.examples")
    return sorted([p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml")
                   and p.name[:-5] + ".toml" not in {v[2] for v in VARIANTS.values()}]
                  + list(VARIANTS))


def builtin_text(name: str) -> str:
    if name not in builtin_names():
        raise ProblemError(f"no built-in problem '{name}'; built-in: {', '.join(builtin_names())}")
    files = resources.files("rbrc_cosim.examples")
    if name in VARIANTS:
        base, after, table = VARIANTS[name]
        text = files.joinpath(f"{base}.toml").read_text()
        i = text.index("\n", text.index(after)) + 1
        return text[:i] + files.joinpath(table).read_text() + text[i:]
    return files.joinpath(f"{name}.toml").read_text()


def load_problem(source: str | Path, *, quiet: bool = False) -> Problem:
    """Read a problem from a built-in name (``four-storey``) or a TOML file path.

    A file whose values are still marked ``# ASSUMED`` (the placeholders ``rbrc import``
    writes) is read, and a warning names each such value and its line, unless ``quiet``.

    Raises:
        ProblemError: the file is missing, is not TOML, or a field is invalid; the message
        names the field, the value given and what is allowed.
    """
    source = str(source)
    if source in builtin_names():
        return parse_problem(builtin_text(source), source)
    path = Path(source)
    if path.exists() and not path.is_dir():
        regular_input(path, "a problem file (TOML)")
    if not path.is_file():
        raise ProblemError(f"'{source}' is neither a built-in problem "
                           f"({', '.join(builtin_names())}) nor a file")
    text = read_text(path, "a problem file (TOML)")
    problem = parse_problem(text, path.stem, str(path.resolve().parent))
    marked = placeholders(text)
    if marked:
        problem = problem.model_copy(update={"placeholders": tuple(marked)})
        if not quiet:
            import logging
            logging.getLogger("rbrc_cosim").warning(placeholder_message(path.name, marked))
    return problem


def placeholders(text: str) -> list[str]:
    """The values a problem file marks ``# ASSUMED`` (a comment that starts with the word,
    after the value or on the line above it), as "key (line n)": the key with its table
    (``amd.mass_ratio``, ``quantities[3].threshold``)."""
    import re
    table, counts, out, pending = "", {}, [], False
    for n, line in enumerate(text.splitlines(), start=1):
        code, _, comment = line.partition("#")
        marked = comment.strip().startswith("ASSUMED")
        head = re.match(r"\s*(\[\[?)\s*([^\]]+?)\s*\]", code)
        if head:
            name = head.group(2)
            if head.group(1) == "[[":
                counts[name] = counts.get(name, 0) + 1
                name = f"{name}[{counts[name]}]"
            table = name
            continue
        if "=" not in code:
            pending = pending or (marked and not code.strip())
            continue
        if marked or pending:
            key = code.split("=", 1)[0].strip()
            out.append(f"{'.'.join(x for x in (table, key) if x)} (line {n})")
        pending = False
    return out


def placeholder_message(name: str, marked: list[str]) -> str:
    return (f"{name} still holds {len(marked)} placeholder value"
            f"{'s' if len(marked) != 1 else ''} marked ASSUMED (set them to your problem's "
            f"before trusting a result): {', '.join(marked)}")


def parse_problem(text: str, label: str = "problem", folder: str = "") -> Problem:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ProblemError(f"{label}: not valid TOML: {e}") from None
    data.setdefault("name", label)
    if folder:
        data["folder"] = folder
    try:
        checked = Problem.model_validate(data)
    except ValidationError as e:
        raise ProblemError(f"{label}: " + _describe(e)) from None
    try:
        return derive(checked)
    except ValueError as e:
        raise ProblemError(f"{label}: {e}") from None


def _describe(e: ValidationError) -> str:
    lines = []
    for err in e.errors():
        loc = ".".join(str(x) for x in err["loc"] if not str(x).startswith("function-"))
        msg = err["msg"].removeprefix("Value error, ")
        given = err.get("input")
        if not loc:
            lines.append(msg)
        elif isinstance(given, (dict, list)) or err["type"] == "missing":
            lines.append(f"field `{loc}`: {msg}")
        else:
            lines.append(f"field `{loc}`: {msg} (given: {given!r})")
    return "; ".join(lines)
