"""Errors that reach the user as one line and exit status 2."""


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
