"""Errors that reach the user as one line and exit status 2."""

import errno

# OSErrors about a path's name rather than the file system's state: the user's input, never a bug of fxval's.
PATH_NAME_ERRNOS = frozenset({errno.ENAMETOOLONG, errno.ELOOP, errno.ENOTDIR, errno.EILSEQ})
SHOWN_NAME_LIMIT = 80  # characters of a path shown in a message; a longer one is cut, with its length


class InputError(Exception):
    """Bad user input: one line that names the file/key/value and what is wrong."""


class EnvironmentProblem(InputError):
    """The machine lacks something fxval needs (EGL, a usable Mitsuba variant); the message says what to fix."""


class CaseError(InputError):
    """One case cannot be computed: a render with NaN or Inf pixels, a mask that selects no pixels, a figure
    that cannot be measured. In a run it is that case's error (status "error" in results.json; the other
    cases go on, the run exits 1). Where the images are the user's own input (``fxval compare``, the
    metric functions called directly), it is bad input like any other :class:`InputError`."""


def one_line(message: str) -> str:
    """``message`` as one printable line: a name with a newline or a control character in it (a scene key
    ``"a\\nb"``, a NUL) is shown escaped, as Python writes it, instead of breaking the line."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in str(message).strip())


def shown_name(name, limit: int = SHOWN_NAME_LIMIT) -> str:
    """``name`` (a path, a case name) as one short printable string: control characters and undecodable
    bytes escaped, anything past ``limit`` characters cut and its full length given."""
    text = one_line(name)
    if len(text) <= limit:
        return text
    return f"{text[:limit - 20]}... ({len(str(name))} characters)"


def path_name_problem(err: OSError) -> str | None:
    """One line for an OSError about a path's name (too long, a loop of links, a file used as a folder,
    bytes the file system refuses): ``PATH: STRERROR``; None for any other OSError."""
    if err.errno not in PATH_NAME_ERRNOS:
        return None
    return f"{shown_name(err.filename)}: {err.strerror}" if err.filename is not None else one_line(err.strerror)
