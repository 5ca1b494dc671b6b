"""The one exception type that the CLI turns into a single line instead of a traceback.

Every package (``devices``, ``sim``, ``render``, ``interact``) raises a subclass of
:class:`UserError` for problems the user can fix: a malformed config, a bad argument, an
absent device.
"""


class UserError(Exception):
    """A problem in the user's input or environment; its message is shown as one line."""


class ConfigError(UserError):
    """A configuration file or option that is missing, malformed or out of range."""
