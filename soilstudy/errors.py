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
