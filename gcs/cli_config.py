"""The configuration file of `link-gcs run`, `link-gcs serve` and `link-demo` (`--config
FILE`), and `--print-config`.

The file is TOML, one key per option: the key is the long option's name without its two
dashes, spelt with dashes as on the command line (`altitude-m = 12` for `--altitude-m 12`);
a flag is `true` or `false`, a repeatable option a list of strings (`connect = [...]`), a
file name relative to the current directory, as on the command line. The
command line overrides the file: a flag or option given there wins, and a repeatable one given
there replaces the file's list. A key that is no option (with the closest option name
suggested), a value of the wrong type or outside its range, a missing or unreadable file or
broken TOML is refused in one line naming the file and the key (`ConfigError`, before anything
opens a socket). `--print-config` writes the resolved options as such a file (options not set
left out), which `--config` reads back to the same run.

Sans-I/O but for reading the file: argparse's own actions say what each key is.
"""

from __future__ import annotations

import argparse
import difflib
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from gcs.mavlink.tlog import os_reason
from linkwire.argtypes import RangedFloat, RangedInt

#: The options that are not configuration: what a file cannot hold.
NOT_CONFIG = frozenset({"help", "version", "config", "print_config"})


class ConfigError(ValueError):
    """A configuration file that cannot be used; the message is one line."""


def add_config_options(p: argparse.ArgumentParser) -> None:
    """--config FILE and --print-config."""
    c = p.add_argument_group("configuration file (docs/ground-station.md)")
    c.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="read the options from a TOML file: keys are the long option names "
                   "without '--' (altitude-m = 12), lists for repeatable options (connect = "
                   "[...]); options given on the command line override it")
    c.add_argument("--print-config", action="store_true",
                   help="print the resolved options as such a TOML file and exit")


def config_actions(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """Each key a configuration file may hold -> the option's action, in --help's order."""
    keys: dict[str, argparse.Action] = {}
    for action in parser._actions:
        longs = [s for s in action.option_strings if s.startswith("--")]
        if action.dest in NOT_CONFIG or not longs:
            continue
        keys.setdefault(longs[0][2:], action)
    return keys


def read_config(path: Path) -> dict[str, Any]:
    """The file's TOML table; a missing, unreadable or broken file is a ConfigError."""
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {os_reason(exc)}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a TOML file (not UTF-8 text)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {' '.join(str(exc).split())}") from None


def config_values(path: Path, table: Mapping[str, Any],
                  parser: argparse.ArgumentParser) -> dict[str, Any]:
    """The options (argparse dest -> value) a file's table sets, each checked as the command
    line checks it; the first unknown key or bad value is a ConfigError."""
    actions = config_actions(parser)
    values: dict[str, Any] = {}
    for key, value in table.items():
        action = actions.get(key)
        if action is None:
            close = difflib.get_close_matches(key, list(actions), n=1)
            if not close and "_" in key:
                close = difflib.get_close_matches(key.replace("_", "-"), list(actions), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"{path}: unknown key {key!r}{hint}: the keys are "
                              f"{parser.prog}'s long options without '--'")
        try:
            values[action.dest] = _checked(action, value)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {key}: {exc}") from None
    return values


def _kind(action: argparse.Action) -> str:
    """What a value of this option must be, in words."""
    if isinstance(action, argparse._StoreTrueAction):
        return "true or false"
    if action.choices is not None:
        return "one of " + ", ".join(repr(c) for c in action.choices)
    if isinstance(action.type, RangedInt):
        return f"a whole number ({action.type})"
    if isinstance(action.type, RangedFloat):
        return f"a number ({action.type})"
    if action.type is Path:
        return "a file name (a string)"
    return "a string"


def _checked(action: argparse.Action, value: Any) -> Any:
    """The option's value from the file's, converted and range-checked as argparse does."""
    if isinstance(action, argparse._StoreTrueAction):
        if not isinstance(value, bool):
            raise ConfigError(f"expected true or false, got {_shown(value)}")
        return value
    if isinstance(action, argparse._AppendAction):
        if not isinstance(value, list):
            raise ConfigError(f"expected a list of {_kind(action).removeprefix('a ')}s "
                              f"(the option is repeatable), got {_shown(value)}")
        return [_one(action, v) for v in value]
    return _one(action, value)


def _one(action: argparse.Action, value: Any) -> Any:
    expected = _kind(action)
    if isinstance(action.type, RangedInt):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(action.type, RangedFloat):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    else:
        ok = isinstance(value, str)
    if not ok:
        raise ConfigError(f"expected {expected}, got {_shown(value)}")
    convert: Callable[[str], Any] = action.type if callable(action.type) else str
    text = repr(float(value)) if isinstance(value, float) else str(value)
    try:
        result = convert(text)
    except (argparse.ArgumentTypeError, ValueError) as exc:
        raise ConfigError(str(exc)) from None
    if action.choices is not None and result not in action.choices:
        raise ConfigError(f"expected {expected}, got {_shown(value)}")
    return result


def _shown(value: Any) -> str:
    """A TOML value as the error names it: its text, or what it is for a table or list."""
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return "a list"
    return repr(value) if isinstance(value, int | float) else type(value).__name__


def config_parsers(parser: argparse.ArgumentParser) -> dict[str | None, argparse.ArgumentParser]:
    """The parsers that take --config: the command -> its parser (None: the parser itself)."""
    found: dict[str | None, argparse.ArgumentParser] = {}
    if any(a.dest == "config" for a in parser._actions):
        found[None] = parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                if any(a.dest == "config" for a in sub._actions):
                    found[name] = sub
    return found


def parse_with_config(parser: argparse.ArgumentParser, argv: Sequence[str] | None,
                      targets: Mapping[str | None, argparse.ArgumentParser]
                      ) -> argparse.Namespace:
    """Parse the command line with its `--config FILE` under it: the file's values become the
    defaults of the parser that has the option (targets: the command -> its parser, None for
    a parser without subcommands), the command line overriding them. A bad file is the
    target's argparse error (one line, status 2)."""
    required = [a for t in targets.values() for a in t._actions if a.required]
    for action in required:  # a required option may come from the file
        action.required = False
    try:
        first = parser.parse_args(argv)
    finally:
        for action in required:
            action.required = True
    path = getattr(first, "config", None)
    target = targets.get(getattr(first, "command", None))
    if path is None or target is None:
        return parser.parse_args(argv)
    try:
        values = config_values(path, read_config(path), target)
    except ConfigError as exc:
        target.error(str(exc))
    lists = {}
    for action in target._actions:
        if action.dest not in values:
            continue
        action.required = False
        if isinstance(action, argparse._AppendAction):  # the command line's list replaces it
            lists[action.dest] = values.pop(action.dest)
    target.set_defaults(**values)
    args = parser.parse_args(argv)
    for dest, items in lists.items():
        if getattr(args, dest) is None:
            setattr(args, dest, items)
    return args


def config_toml(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str:
    """The resolved options as a configuration file (`--print-config`); options not set (None)
    are left out, named in a comment."""
    lines = [f"# {parser.prog}: the resolved options (read back with --config FILE)"]
    unset = []
    for key, action in config_actions(parser).items():
        value = getattr(args, action.dest, None)
        if value is None:
            unset.append(key)
            continue
        lines.append(f"{key} = {toml_value(value)}")
    if unset:
        lines.append(f"# not set: {', '.join(unset)}")
    return "\n".join(lines) + "\n"


def toml_value(value: Any) -> str:
    """A flat value as TOML writes it: a bool, a number, a string (a Path too) or a list."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str | Path):
        return _toml_string(str(value))
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {type(value).__name__} {value!r}")


def _toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'
