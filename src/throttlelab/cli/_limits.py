"""The argparse types of the command-line options, and the argument parser.

One table, :data:`~throttlelab.option_limits.OPTION_LIMITS`, gives every numeric option
its accepted range; the parser's types check it (an error names the option and the
range), ``--help`` shows it and ``docs/inputs.md`` lists it. :class:`ArgumentParser`
reports a usage error as one line ``throttlelab: error: ...`` (no usage dump) and reads a
negative number such as ``-1e-3`` as an option's value (then refused by the range).
Standard library only: the parser is built for ``--help`` and ``--version`` too.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable
from typing import Any, TypedDict

from ..option_limits import OPTION_LIMITS, Limit

__all__ = [
    "OPTION_LIMITS",
    "ArgumentParser",
    "CommandLineError",
    "Limit",
    "limited",
    "limited_list",
]

#: any number with a leading minus sign (argparse alone knows only -1 and -1.5)
_NEGATIVE_NUMBER = re.compile(
    r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE
)


class CommandLineError(Exception):
    """A usage error of the command line (raised instead of printing the usage and exiting)."""


#: where :class:`_StoreOnce` records the options given (removed after parsing)
_GIVEN = "_throttlelab_given"


class _StoreOnce(argparse._StoreAction):
    """``store``, refusing an option given twice (argparse would keep the last silently)."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = namespace.__dict__.setdefault(_GIVEN, {})
        if self.dest in given:
            raise argparse.ArgumentError(
                self, f"given twice ({_shown(given[self.dest])} and {_shown(values)}); give it once"
            )
        given[self.dest] = values
        setattr(namespace, self.dest, values)


def _shown(values: object) -> str:
    if isinstance(values, tuple):
        return ",".join(_shown(v) for v in values)
    return f"{values:g}" if isinstance(values, float) else str(values)


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` with one-line errors, negative numbers as values and
    every value option given at most once (``--settling-time 0.4 --settling-time 0.8`` is
    an error, not the last one kept)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER
        self.register("action", None, _StoreOnce)
        self.register("action", "store", _StoreOnce)

    def parse_known_args(self, args=None, namespace=None):
        """Parse as argparse does; the record of the options given is not left in it."""
        ns, rest = super().parse_known_args(args, namespace)
        vars(ns).pop(_GIVEN, None)
        return ns, rest

    def error(self, message: str) -> None:  # type: ignore[override]
        """Raise :class:`CommandLineError` (``main`` prints it as one line, exit status 2)."""
        raise CommandLineError(" ".join(message.split()))


def _parse(limit: Limit, option: str) -> Callable[[str], float | int]:
    def parse(text: str) -> float | int:
        try:
            value: float | int = int(text) if limit.integer else float(text)
        except ValueError:
            kind = "an integer" if limit.integer else "a number"
            shown = text if len(text) <= 30 else text[:20] + "..."
            raise argparse.ArgumentTypeError(f"expected {kind}, got {shown!r}") from None
        if not limit.integer and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text}")
        low_ok = value > limit.low if limit.open_low else value >= limit.low
        if not (low_ok and value <= limit.high):
            shown = (
                f"{value:g}"
                if isinstance(value, float)
                else (str(value) if len(str(value)) <= 30 else f"a {len(str(value))}-digit integer")
            )
            raise argparse.ArgumentTypeError(
                f"{shown} is outside the accepted range {limit.text()}"
            )
        return value

    parse.__name__ = option  # argparse names the type in some messages
    return parse


class OptionKeywords(TypedDict):
    """The ``type`` and ``help`` keywords of ``add_argument`` for a limited option."""

    type: Callable[[str], Any]
    help: str


def limited(dest: str, help_text: str) -> OptionKeywords:
    """``type`` and ``help`` keyword arguments of the option ``dest`` (its range appended)."""
    limit = OPTION_LIMITS[dest]
    return OptionKeywords(
        type=_parse(limit, dest),
        help=f"{help_text} [{limit.text()}]".replace("%", "%%").replace("%%%%", "%%"),
    )


def limited_list(dest: str, help_text: str) -> OptionKeywords:
    """``type`` and ``help`` of an option taking a comma-separated list of ``dest`` values.

    Each value is checked against the range of ``dest``; an empty list or a value given
    twice is refused. The option's value is a tuple (one value: a tuple of one).
    """
    limit = OPTION_LIMITS[dest]
    one = _parse(limit, dest)

    def parse(text: str) -> tuple[float | int, ...]:
        items = [t.strip() for t in text.split(",")]
        if not any(items):
            raise argparse.ArgumentTypeError(f"no value in {text!r}; give a comma-separated list")
        if not all(items):
            raise argparse.ArgumentTypeError(f"an empty entry in {text!r}")
        values = tuple(one(t) for t in items)
        twice = next((v for k, v in enumerate(values) if v in values[:k]), None)
        if twice is not None:
            raise argparse.ArgumentTypeError(f"{twice:g} is given twice")
        return values

    parse.__name__ = dest  # docs/make_inputs_md.py finds the option's range by this name
    help_ = f"{help_text} [each {limit.text()}]".replace("%", "%%").replace("%%%%", "%%")
    return OptionKeywords(type=parse, help=help_)
