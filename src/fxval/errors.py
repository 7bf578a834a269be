"""Errors that reach the user as one line and exit status 2."""


class InputError(Exception):
    """Bad user input: one line that names the file/key/value and what is wrong."""


class EnvironmentProblem(InputError):
    """The machine lacks something fxval needs (EGL, a usable Mitsuba variant); the message says what to fix."""
