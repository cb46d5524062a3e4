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
* 130 / 143: stopped by Ctrl-C (SIGINT) / SIGTERM; the line says what was kept and how to go on.
"""

from __future__ import annotations

import dataclasses
import difflib
import errno
import inspect
import json
import os
import re
import signal
import sys
import textwrap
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


class Interrupted(KeyboardInterrupt):
    """SIGTERM, raised where the process is, like Ctrl-C's KeyboardInterrupt (so the same cleanup runs)."""

    signum = signal.SIGTERM


def stop_cleanly_on_sigterm() -> None:
    """Make SIGTERM stop this command the way Ctrl-C does: an exception that unwinds through the
    cleanup (staged episodes kept, no half-written folder) to the command's one-line resume hint.
    Only the main thread can set a handler; elsewhere SIGTERM keeps its default."""
    import threading

    def _raise(signum, frame):
        raise Interrupted()

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise)


def as_interrupt(e: BaseException | None) -> KeyboardInterrupt | None:
    """The Ctrl-C (or SIGTERM) behind ``e``, if it is one or was caused by one: an interrupt during an
    extension module's import surfaces as ``ImportError: initialization failed``."""
    seen: set[int] = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


def interrupted_status(e: KeyboardInterrupt) -> int:
    """The exit status after an interruption: 128 + the signal (130 for Ctrl-C, 143 for SIGTERM)."""
    return 128 + int(getattr(e, "signum", signal.SIGINT))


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


def _docstring_args(cls: type) -> tuple[str, dict[str, str]]:
    """A config class's summary line and its ``Args:`` entries (``a / b: text`` gives both names)."""
    doc = inspect.getdoc(cls) or ""
    lines = doc.splitlines()
    summary = "" if doc.startswith("Args:") else doc.split("\n\n", 1)[0].replace("\n", " ").replace("``", "`")
    entries: dict[str, list[str]] = {}
    at = next((i for i, line in enumerate(lines) if line.strip() == "Args:"), None)
    if at is None:
        return summary, {}
    body = lines[at + 1 :]
    indent = next((len(x) - len(x.lstrip()) for x in body if x.strip()), 0)
    entry = re.compile(r"^([a-z_][a-z0-9_]*(?: / [a-z_][a-z0-9_]*)*): (.*)$")
    current: list[str] = []
    for line in body:
        if not line.strip():
            continue
        depth = len(line) - len(line.lstrip())
        m = entry.match(line.strip()) if depth == indent else None
        if m:
            current = [m.group(2)]
            for name in m.group(1).split(" / "):
                entries[name] = current  # one list: its continuation lines reach every name
        elif depth > indent and current:
            current.append(line.strip())
        elif depth < indent:
            break
    return summary, {k: " ".join(v).replace("``", "`") for k, v in entries.items()}


def _default_text(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return "required"
    if dataclasses.is_dataclass(value) or (value is None and "Config" in str(f.type) and "|" in str(f.type)):
        return "off" if value is None else "its defaults"
    if isinstance(value, tuple):
        value = list(value)
    if value is None:
        return "none"
    return json.dumps(value) if isinstance(value, (str, list, bool)) else str(value)


def short_help(config_class: type, prog: str, extra: dict[str, str] | None = None) -> str:
    """``--help``: the command's flags, one entry each, with what it does and its default. Nested
    settings (``--env.*``, ``--policy.*``) are named once; ``--help_all`` lists every nested flag."""
    summary, args = _docstring_args(config_class)
    lines = [f"usage: {prog} [--flag=value ...]   (--help_all: every nested flag too)", "", summary, ""]
    for f in dataclasses.fields(config_class):
        if not f.init:
            continue
        text = (extra or {}).get(f.name) or args.get(f.name, "")
        nested = dataclasses.is_dataclass(f.type) or "Config" in str(f.type)
        flag = f"--{f.name}.*" if nested else f"--{f.name}"
        lines.append(f"  {flag}  (default: {_default_text(f)})")
        lines += [f"      {chunk}" for chunk in textwrap.wrap(text, 92)] if text else []
    lines += ["", "--config_path=FILE (JSON or YAML) loads the settings from a file; flags after it override."]
    return "\n".join(lines)


def _one_line_unknown_flags(parser, prog: str) -> None:
    """A mistyped flag is one line naming it and the closest valid one (argparse prints the whole usage)."""
    flags = sorted({o for a in parser._actions for o in a.option_strings if o.startswith("--")})

    def error(message: str):
        m = re.search(r"unrecognized arguments: (.*)", message)
        if m:
            word = next((w for w in m.group(1).split() if w.startswith("-")), m.group(1).split()[0])
            name = word.split("=", 1)[0]
            close = difflib.get_close_matches(name, flags, n=1, cutoff=0.6)
            hint = f"did you mean {close[0]}?" if close else f"see {prog} --help"
            fail(prog, f"unknown flag {name}; {hint}")
        fail(prog, f"{one_line(message)} (see {prog} --help)")

    parser.error = error


def parse[T](
    config_class: type[T],
    prog: str,
    argv: list[str] | None,
    hints: dict[str, str] | None = None,
    flag_help: dict[str, str] | None = None,
) -> T:
    """``draccus.parse`` of ``argv`` (None: the command line); a flag value of the wrong type, an
    unknown flag or a ``--config_path`` that cannot be read is a one-line error instead of a
    traceback or a page of usage. ``hints`` maps a word of draccus' message (e.g. a flag's name) to
    text appended to the error. ``--help`` is :func:`short_help` (``flag_help`` replaces a flag's
    text there); ``--help_all`` is draccus' full listing."""
    args = sys.argv[1:] if argv is None else list(argv)
    if "--help" in args or "-h" in args:
        try:
            print(short_help(config_class, prog, flag_help), flush=True)
        except BrokenPipeError:  # `--help | head`: the reader left
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - the interpreter's final flush goes here
        sys.exit(0)
    args = ["--help" if a == "--help_all" else a for a in args]
    try:
        parser = draccus.argparsing.ArgumentParser(config_class=config_class, prog=prog)
        _one_help_line_per_flag(parser.parser)
        _one_line_unknown_flags(parser.parser, prog)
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
