"""Error types for input a user can fix.

Each carries a message that says what is wrong and how to fix it; the command line
prints it on one line and exits with status 2.
"""


class SoilstudyError(Exception):
    """Base class for every error caused by the user's input, not by a bug."""


class DataError(SoilstudyError):
    """A data file (CSV) is missing, malformed or physically impossible."""


class ConfigError(SoilstudyError):
    """A configuration file (TOML) has an unknown key, a bad range or a bad value."""


class ParameterError(SoilstudyError):
    """A simulation parameter document is incomplete or out of physical bounds."""


class AnalysisError(SoilstudyError):
    """The data cannot support the requested analysis (too few levels, no residual df, ...)."""


def did_you_mean(unknown, choices) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``choices`` to the unknown name (or to each of a set of
    them), by difflib's ratio (at least 0.7); an empty string where none is close."""
    import difflib

    words = [unknown] if isinstance(unknown, str) else sorted(unknown)
    choices = [str(c) for c in choices]
    pairs = [(w, m[0]) for w in words if (m := difflib.get_close_matches(str(w), choices, n=1, cutoff=0.7))]
    if not pairs:
        return ""
    if len(words) == 1:
        return f" (did you mean {pairs[0][1]!r}?)"
    return " (did you mean " + ", ".join(f"{m!r} for {w!r}" for w, m in pairs) + "?)"
