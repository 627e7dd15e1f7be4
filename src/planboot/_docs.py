"""The documentation site's generated pages (``docs/hooks.py`` puts them in place).

``task_reference_markdown()`` is the task-file reference, read from the dataclasses that
``planboot.tasks.spec`` assembles and the checks their fields declare (``spec.FIELD_CHECKS``);
``cli_reference_markdown()`` is the command-line reference, read from ``planboot.cli.build_parser()``.
Generated, so neither can drift from the code.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import types
from typing import Any, get_args, get_origin, get_type_hints

from planboot.cli import build_parser
from planboot.registry import POLICIES, SEARCHES
from planboot.tasks.spec import TaskSpec, task_fields

TASK_MARKER = "<!-- planboot:task-reference -->"
CLI_MARKER = "<!-- planboot:cli-reference -->"


# ------------------------------------------------------------------------------------- task file
def _type_name(hint: Any) -> str:
    if isinstance(hint, types.UnionType):
        return " or ".join(_type_name(h) for h in get_args(hint))
    if get_origin(hint) is tuple:
        inner = get_args(hint)[0]
        if dataclasses.is_dataclass(inner):
            return "array of tables"
        return f"list of {_type_name(inner)}"
    return {str: "string", int: "integer", float: "number", bool: "boolean"}.get(
        hint, getattr(hint, "__name__", str(hint))
    )


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        return f"`{_toml(f.default)}`"
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return "a table"
    return "required"


def bound_text(bound: int | float) -> str:
    """``≤ 100 000`` (a count, its thousands apart) or ``≤ 1`` (a number)."""
    return f"≤ {bound:,}".replace(",", " ") if isinstance(bound, int) else f"≤ {bound:g}"


def _constraints(key: str, f: dataclasses.Field) -> str:
    """What the field's metadata (``tasks.spec.FIELD_CHECKS``) and the registry accept, in words."""
    checks = f.metadata
    out = []
    if checks.get("positive"):
        out.append("> 0")
    if checks.get("non_negative"):
        out.append("≥ 0")
    if "at_most" in checks:
        out.append(bound_text(checks["at_most"]))
    if "length" in checks:
        out.append(f"{checks['length']} numbers")
    accepted = {"policy": tuple(POLICIES), "search.algorithm": ("",) + tuple(SEARCHES)}
    names = checks.get("one_of", accepted.get(key))
    if names is not None:
        out.append("one of " + ", ".join(f"`{_toml(v)}`" for v in names))
    return "; ".join(out)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _tables(cls: type, prefix: str, array: bool = False):
    """(table name, dataclass, is an array of tables) for ``cls`` and every table nested in it."""
    yield prefix, cls, array
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        key = f"{prefix}.{f.name}" if prefix else f.name
        if dataclasses.is_dataclass(hint):
            yield from _tables(hint, key)
        elif get_origin(hint) is tuple and dataclasses.is_dataclass(get_args(hint)[0]):
            yield from _tables(get_args(hint)[0], key, array=True)


def task_keys() -> list[str]:
    """Every key a task file may hold, dotted (``search.rollouts``), as the reference lists them."""
    return [key for key, _, _ in task_fields()]


def task_reference_markdown() -> str:
    """The task-file reference: per table, its docstring and a table of key | type | default |
    constraints, generated from ``planboot.tasks.spec``."""
    parts = []
    for prefix, cls, array in _tables(TaskSpec, ""):
        title = "Top level" if not prefix else (f"[[{prefix}]]" if array else f"[{prefix}]")
        parts.append(f"## {title}\n")
        parts.append(f"`{cls.__name__}` (`{cls.__module__}.{cls.__qualname__}`)\n")
        doc = inspect.getdoc(cls)
        if doc and not doc.startswith(f"{cls.__name__}("):  # not dataclass's generated signature
            parts.append(doc.strip() + "\n")
        rows = ["| key | type | default | constraints |", "|---|---|---|---|"]
        hints = get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if cls is TaskSpec and f.name in ("path", "extensions"):
                continue
            hint = hints[f.name]
            key = f"{prefix}.{f.name}" if prefix else f.name
            if dataclasses.is_dataclass(hint):
                kind, default = f"table `[{key}]`", "its defaults"
            elif get_origin(hint) is tuple and dataclasses.is_dataclass(get_args(hint)[0]):
                kind, default = f"array of tables `[[{key}]]`", "`[]`"
            else:
                kind, default = _type_name(hint), _default(f)
            rows.append(f"| `{key}` | {_cell(kind)} | {_cell(default)} | {_cell(_constraints(key, f))} |")
        parts.append("\n".join(rows) + "\n")
    return "\n".join(parts)


# ------------------------------------------------------------------------------------------- CLI
def _subcommands(parser: argparse.ArgumentParser, prefix: str = "") -> list[tuple[str, str, argparse.ArgumentParser]]:
    """(name, help, parser) of every subcommand, a group's actions after it (``demo``, ``demo import``)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            out = []
            for name, p in action.choices.items():
                out.append((prefix + name, helps.get(name, ""), p))
                out.extend(_subcommands(p, f"{prefix}{name} "))
            return out
    return []


def _option_row(action: argparse.Action) -> str:
    if action.option_strings:
        name = ", ".join(action.option_strings)
        if action.nargs != 0:
            metavar = action.metavar or (
                "{" + ",".join(map(str, action.choices)) + "}" if action.choices else action.dest.upper()
            )
            name += f" {metavar}"
    else:
        name = action.metavar or action.dest
        if action.choices:
            name += " {" + ",".join(map(str, action.choices)) + "}"
    help_ = (action.help or "").replace("%%", "%")
    return f"| `{_cell(name)}` | {_cell(help_)} |"


def _wide(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.formatter_class = lambda prog: argparse.HelpFormatter(prog, width=100)  # the same on any terminal
    return parser


def cli_reference_markdown() -> str:
    """Every ``planboot`` subcommand with its usage and options, generated from
    ``planboot.cli.build_parser()``."""
    parser = _wide(build_parser())
    parts = ["```text\n" + parser.format_usage().strip() + "\n```\n"]
    for name, help_, sub in _subcommands(parser):
        _wide(sub)
        parts.append(f"### `planboot {name}`\n")
        if help_:
            parts.append(help_[0].upper() + help_[1:] + ".\n")
        parts.append("```text\n" + sub.format_usage().strip() + "\n```\n")
        rows = [_option_row(a) for a in sub._actions if not isinstance(a, argparse._HelpAction)]
        if rows:
            parts.append("\n".join(["| argument | what it does |", "|---|---|", *rows]) + "\n")
    return "\n".join(parts)
