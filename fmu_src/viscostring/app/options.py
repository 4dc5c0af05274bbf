"""Command-line conventions shared by every subcommand: one error style, exit codes, defaults in --help.

- Usage errors (an unknown option, a value of the wrong type or outside its allowed range, a file
  named on the command line that does not exist) print ``viscostring CMD: error: ...`` on one
  line and exit 2, as argparse does.
- Runtime failures (the command was valid but the work failed: a bad case file, a failing build,
  simulation or sweep point) print the same one-line ``viscostring CMD: error: ...`` and exit 1.
- Every option's help states its unit and its default (:func:`option`).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

#: Exit codes.
OK, FAILED, USAGE = 0, 1, 2


class Failure(Exception):
    """A runtime failure the user can act on: printed as one line, exit code 1."""


class UsageError(Exception):
    """A usage error found after parsing (e.g. two options that contradict): exit code 2."""


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``prog: error: message``) and exit code 2."""

    def error(self, message):
        self.exit(USAGE, f"{self.prog}: error: {message}\n")


def shown(value) -> str:
    """A default as --help shows it."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return " ".join(shown(v) for v in value) if value else "none"
    if isinstance(value, Path):
        return str(value)
    return "none" if value is None else str(value)


def option(parser, *flags, help: str, unit: str = "", default=None, show=None, **kwargs):
    """``parser.add_argument`` whose help reads ``help [unit] (default: ...)``.

    ``show`` is what the help gives as the default when it differs from the argparse default
    (options whose argparse default is None because a case file may set them).
    """
    text = help.rstrip(".")
    if unit and unit != "1":
        text += f" [{unit}]"
    text += f" (default: {shown(default if show is None else show)})"
    return parser.add_argument(*flags, default=default, help=text.replace("%", "%%"), **kwargs)


def flag(parser, *flags, help: str):
    """A switch (store_true), off by default."""
    return parser.add_argument(*flags, action="store_true", help=help.rstrip(".") + " (default: off)")


def checked(convert, check, name: str):
    """An argparse ``type``: convert the text, then ``check(name, value)``; errors are usage errors."""
    def parse(text: str):
        try:
            return check(name, convert(text))
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parse.__name__ = getattr(convert, "__name__", "value")
    return parse


def existing_file(text: str) -> Path:
    """An argparse ``type`` for an input file that must exist."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text!r} does not exist")
    return path


def finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"expected a finite number, got {text!r}")
    return value


def floats(text: str) -> list:
    """Comma-separated numbers."""
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def warn(prog: str, message: str) -> None:
    print(f"{prog}: warning: {message}", file=sys.stderr)


class Progress:
    """A progress bar on stderr (tqdm), usable as progress(k, total)."""

    def __init__(self, label: str, enabled: bool = True):
        self.label, self.enabled, self._bar = label, enabled, None

    def __call__(self, k: int, total: int) -> None:
        if not self.enabled:
            return
        if self._bar is None:
            from tqdm import tqdm
            self._bar = tqdm(total=total, desc=self.label, unit="step", leave=True, file=sys.stderr)
        self._bar.update(k - self._bar.n)

    def close(self):
        if self._bar is not None:
            self._bar.close()
