"""Our exception classes.

Every error a user can cause is a :class:`TopomapError`; its message is one line that
names the file (or setting) and what is wrong. The CLI prints it on stderr and exits
with :attr:`TopomapError.exit_code` (1 bad data, 2 usage).
"""


class TopomapError(Exception):
    """Base class: a problem with the user's data or settings, reported in one line."""

    exit_code = 1

    def __init__(self, message: str):
        # One line, always: a batch user greps stderr.
        super().__init__(" ".join(str(message).split()))


class MapError(TopomapError):
    """A map image or its YAML is malformed or unusable."""


class ConfigError(TopomapError):
    """A configuration file or a --set override is invalid."""


class SettingError(ConfigError):
    """A --set override on the command line is invalid: a usage error (DESIGN §13)."""

    exit_code = 2


class ModelError(TopomapError):
    """A model file is malformed, of another version, or does not fit the settings."""


class LabelError(TopomapError):
    """A labelled map or legend is malformed."""


class TrajectoryError(TopomapError):
    """A pose file or laser log is malformed."""


class LogError(TrajectoryError):
    """A recorded laser log (CARMEN) or ROS bag is malformed or unusable: names the file and line/message."""


class OutputError(TopomapError):
    """An output cannot be written (exists without --overwrite, folder missing, ...)."""


class UsageError(TopomapError):
    """The command line itself is wrong."""

    exit_code = 2
