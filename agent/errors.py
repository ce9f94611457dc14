"""Errors the agent package raises for bad user input (files, arguments)."""


class AgentInputError(ValueError):
    """A user-supplied input (trajectory file, option value) is invalid.

    The message is one line saying what is wrong and how to fix it; the command line
    prints it without a traceback.
    """
