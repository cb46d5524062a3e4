"""What every ``advcurio-*`` command does with bad input: one line on stderr, exit status 2."""

from __future__ import annotations

import sys
from typing import NoReturn, TypeVar

import draccus

T = TypeVar("T")


def fail(prog: str, message: str, code: int = 2) -> NoReturn:
    """Print ``prog: error: message`` on stderr and exit with ``code`` (2: bad input)."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    sys.exit(code)


def parse(config_class: type[T], prog: str, argv: list[str] | None) -> T:
    """``draccus.parse`` of ``argv`` (None: the command line); a flag value of the wrong type is a
    one-line error instead of a traceback."""
    try:
        return draccus.parse(config_class, args=sys.argv[1:] if argv is None else argv)
    except draccus.utils.DecodingError as e:
        fail(prog, f"bad flag value: {' '.join(str(e).split())}")
