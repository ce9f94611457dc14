"""Errors the app package raises for bad user input or unusable streams."""


class UserError(Exception):
    """Something the user can fix (argument, file, stream not found).

    The command line prints ``errp-irl: error: <message>`` and exits with status 2.
    """
