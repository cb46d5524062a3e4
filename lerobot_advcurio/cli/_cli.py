"""What every ``advcurio-*`` command does when it cannot go on: one line on stderr, ``PROG: error: MESSAGE``,
naming the problem and the fix, no traceback, and nothing half-written.

Exit status:

* 2: bad input (a flag value, a missing or unreadable ``--config_path``, a checkpoint that does not
  load, a folder in the way); fix the command line.
* 1: the environment failed the run (disk full, read-only or permission-denied folder, an I/O
  error): :func:`os_error` words the ``OSError``. The command line was fine; fix the machine and
  rerun (collections resume with ``--resume=true``). ``advcurio-convert-robonet`` also exits 1
  when nothing could be converted.
* 3: the hub push failed after the local dataset was complete.
"""

from __future__ import annotations

import errno
import os
import re
import sys
from pathlib import Path
from typing import NoReturn, TypeVar

import draccus

T = TypeVar("T")

BAD_INPUT = 2
ENVIRONMENT = 1  # exit status for an OSError: disk full, read-only, no permission, I/O error

_NO_SPACE = {errno.ENOSPC, errno.EDQUOT}
_NOT_WRITABLE = {errno.EROFS, errno.EACCES, errno.EPERM}


def fail(prog: str, message: str, code: int = BAD_INPUT) -> NoReturn:
    """Print ``prog: error: message`` on stderr and exit with ``code`` (2: bad input)."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    sys.exit(code)


def one_line(text: object) -> str:
    return " ".join(str(text).split())


def _config_path(args: list[str]) -> str | None:
    for i, arg in enumerate(args):
        if arg.startswith("--config_path="):
            return arg.partition("=")[2]
        if arg == "--config_path" and i + 1 < len(args):
            return args[i + 1]
    return None


_SIZE = re.compile(r"^\s*[\[(]?\s*(\d+)\s*[,x ]\s*(\d+)\s*[\])]?\s*$")
SIZE_HINT = " (write it as H,W, e.g. --image_size=48,64)"


def size_flags(argv: list[str], flag: str = "--image_size") -> list[str]:
    """``argv`` with every form of an ``H,W`` flag turned into draccus' ``[H,W]``: ``--image_size=48,64``,
    ``=48x64``, ``=[48,64]``, ``=(48, 64)``, ``--image_size 48,64`` and ``--image_size 48 64``."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        key, eq, value = arg.partition("=")
        if key == flag and not eq and i + 1 < len(argv):  # the value in the next word(s)
            nxt = argv[i + 1]
            if i + 2 < len(argv) and nxt.isdigit() and argv[i + 2].isdigit():
                value, i = f"{nxt},{argv[i + 2]}", i + 2
            else:
                value, i = nxt, i + 1
            key, eq = flag, "="
        if key == flag and eq and (m := _SIZE.match(value)):
            arg = f"{flag}=[{m.group(1)},{m.group(2)}]"
        elif key == flag and eq:
            arg = f"{flag}={value}"
        out.append(arg)
        i += 1
    return out


def _one_help_line_per_flag(parser) -> None:
    """draccus files a nested config's ``--<group>`` (config file) flag twice in ``--help``'s
    options group; keep each flag once."""
    for group in parser._action_groups:
        seen: set[tuple[str, ...]] = set()
        kept = []
        for action in group._group_actions:
            flags = tuple(action.option_strings)
            if not flags or flags not in seen:
                kept.append(action)
            seen.add(flags)
        group._group_actions[:] = kept


def parse[T](config_class: type[T], prog: str, argv: list[str] | None, hints: dict[str, str] | None = None) -> T:
    """``draccus.parse`` of ``argv`` (None: the command line); a flag value of the wrong type or a
    ``--config_path`` that cannot be read is a one-line error instead of a traceback. ``hints`` maps
    a word of draccus' message (e.g. a flag's name) to text appended to the error."""
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        parser = draccus.argparsing.ArgumentParser(config_class=config_class, prog=prog)
        _one_help_line_per_flag(parser.parser)
        return parser.parse_args(args)
    except draccus.utils.DecodingError as e:
        message = one_line(e)
        hint = next((h for word, h in (hints or {}).items() if word in message), "")
        fail(prog, f"bad flag value: {message}{hint}")
    except draccus.utils.ParsingError as e:
        cause = f": {one_line(e.__cause__)}" if e.__cause__ is not None else ""
        if str(e).startswith("Failed to load config"):  # the file is no valid JSON/YAML
            fail(
                prog,
                f"--config_path {_config_path(args)} is not a readable config file{cause}; fix it or write it again",
            )
        fail(prog, f"bad flag value: {one_line(e)}{cause}")
    except OSError as e:  # parsing opens only the --config_path file (and files it includes)
        path = e.filename or _config_path(args)
        where = "" if path is None or os.path.isabs(path) else f" (relative to {os.getcwd()})"
        fail(prog, f"cannot read --config_path {path}: {one_line(e.strerror or e)}; check the path{where}")


def os_error(e: OSError, where: str | Path, rerun: str, not_writable: str) -> str:
    """One line for an ``OSError`` met while writing under ``where``: the path (the error's own when
    it names one), the errno reason and the fix: ``not_writable`` when the folder is read-only or
    not ours to write, else free space (disk full) or fix the cause, then ``rerun`` (e.g. "rerun")."""
    from PIL import UnidentifiedImageError

    reason = one_line(e.strerror or e) or type(e).__name__
    if isinstance(e, UnidentifiedImageError):
        # LeRobot's image writer only prints its own failures; reading the frame back for the episode
        # statistics then fails: "cannot identify image file '<png>'"
        frame = re.search(r"'([^']+)'", str(e))
        folder = Path(frame.group(1)).parent if frame else where
        return f"could not write frames under {folder} (disk full?): {reason}; free space and {rerun}"
    path = e.filename or where
    if e.errno in _NO_SPACE:
        return f"no space left on device writing {path}; free space and {rerun}"
    if e.errno in _NOT_WRITABLE:
        return f"cannot write {path}: {reason.lower()}; {not_writable}"
    return f"{reason}: {path}; fix that and {rerun}"
