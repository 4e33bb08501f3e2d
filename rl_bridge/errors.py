"""Errors that mean "the user's input is wrong", as opposed to a bug.

Scripts catch `UserError` at the top level and print its one-line message with exit code 2,
so a bad config, dataset or checkpoint never ends in a traceback.
"""


class UserError(Exception):
    """Bad input from the user: the message names the field or file and what is allowed."""


class ConfigError(UserError):
    """A config key is unknown, ill-typed or out of range."""


class CheckpointError(UserError):
    """A checkpoint is missing, corrupt, unsafe or incompatible."""


class DatasetError(UserError):
    """A demonstration dataset is missing, empty, corrupt or does not match the config."""
