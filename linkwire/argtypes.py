"""Command-line pieces of both programs: one-line argparse errors, ranged number types, the
`--version` option and the exit-status epilog of --help.

A ranged type is an argparse `type=` that refuses, in one line naming the range, a value
outside it, NaN, an infinity or a word; its str() is the range, so that `--help` shows it
(`range_help`).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NoReturn, Protocol

EXIT_USAGE = 2
#: The distribution (pyproject's `name`) whose version `--version` prints.
DISTRIBUTION = "link-fleet"


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line, `PROG: error: MESSAGE (see PROG --help)`, status 2;
    pass it as `parser_class` to `add_subparsers` so that subcommands' parsers are too."""

    def error(self, message: str) -> NoReturn:
        prog = self.prog.split()[0]
        self.exit(EXIT_USAGE, f"{prog}: error: {' '.join(message.split())} "
                  f"(see {prog} --help)\n")


def package_version() -> str:
    """The installed package's version (pyproject's `version`), as importlib.metadata reads it."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "(not installed)"


def add_version_option(parser: argparse.ArgumentParser, prog: str) -> None:
    """`--version`: prints `PROG VERSION` (`link-gcs 0.1.0`) and exits 0, as PX4's and
    MAVSDK's tools do; the program's own name, also on a subcommand's parser."""
    parser.add_argument("--version", action="version", version=f"{prog} {package_version()}",
                        help="print the program's version and exit")


def exit_status_epilog(meanings: Mapping[int, str], of: str = "") -> str:
    """--help's epilog: `exit status: 0 linked, 1 failed, ...` (`exit status of OF: ...`), in
    the order of the codes (the program's own constants, so that it cannot drift from what
    the program returns)."""
    head = f"exit status of {of}" if of else "exit status"
    return f"{head}: " + ", ".join(f"{code} {what}" for code, what in sorted(meanings.items()))


def number_text(x: float) -> str:
    """A range's bound as people write it: 3 not 3.0, 1e+06 for a million."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def span_text(lo: float, hi: float, unit: str = "", lo_open: bool = False) -> str:
    """`0.1 to 50 m/s`, or `more than 0, up to 10 m` when lo is excluded."""
    unit = f" {unit}" if unit else ""
    if lo_open:
        return f"more than {number_text(lo)}, up to {number_text(hi)}{unit}"
    return f"{number_text(lo)} to {number_text(hi)}{unit}"


def out_of_span(value: float, lo: float, hi: float, lo_open: bool = False) -> str | None:
    """What a number outside the range must be instead (the words after "must"), or None
    when it is inside: finite, positive, at least lo, at most hi."""
    if not math.isfinite(value):
        return "be a finite number"
    if value < lo or (lo_open and value == lo):
        if value < 0 <= lo:
            return "not be negative"
        if value <= 0 <= lo:
            return "be positive"
        return f"be {'more than' if lo_open else 'at least'} {number_text(lo)}"
    if value > hi:
        return f"be at most {number_text(hi)}"
    return None


@dataclass(frozen=True)
class RangedInt:
    """argparse type: a whole number from lo to hi; str() is the range, for --help."""

    lo: int
    hi: int

    def __str__(self) -> str:
        return f"{self.lo} to {self.hi}"

    def __call__(self, text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if self.lo <= value <= self.hi:
            return value
        rule = f"at least {self.lo}" if value < self.lo else f"at most {self.hi}"
        raise argparse.ArgumentTypeError(f"must be {rule}, got {value} (allowed: {self})")


class Span(Protocol):
    """A range of numbers as a table of valid values writes it (gcs.guidance.params.RANGES)."""

    @property
    def lo(self) -> float: ...

    @property
    def hi(self) -> float: ...

    @property
    def unit(self) -> str: ...

    @property
    def lo_open(self) -> bool: ...


@dataclass(frozen=True)
class RangedFloat:
    """argparse type: a finite number from lo (excluded if lo_open) to hi, or +inf for one of
    the words in `infinite`; str() is the range with its unit, for --help. `name` is the
    quantity's symbol in messages (Wr, K, delta)."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    name: str = ""
    infinite: tuple[str, ...] = ()

    @classmethod
    def of(cls, span: Span, name: str = "") -> RangedFloat:
        """The argparse type of a range written elsewhere (one table, many readers)."""
        return cls(span.lo, span.hi, span.unit, lo_open=span.lo_open, name=name)

    def __str__(self) -> str:
        span = span_text(self.lo, self.hi, self.unit, self.lo_open)
        return f"{span}, or {self.infinite[0]}" if self.infinite else span

    def __call__(self, text: str) -> float:
        if text.strip().lower() in self.infinite:
            return math.inf
        subject = f"{self.name} " if self.name else ""
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        rule = out_of_span(value, self.lo, self.hi, self.lo_open)
        if rule is None:
            return value
        raise argparse.ArgumentTypeError(
            f"{subject}must {rule}, got {text.strip()} (allowed: {self})")


def range_help(text: str, kind: RangedInt | RangedFloat, default: float | str | None = None) -> str:
    """`TEXT (RANGE, default D)` for --help (a % escaped for argparse)."""
    if isinstance(default, int | float):
        default = number_text(default)
    tail = "" if default is None else f", default {default}"
    return f"{text} ({kind}{tail})".replace("%", "%%")
