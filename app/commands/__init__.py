"""One module per ``errp-irl`` sub-command.

Each module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
Heavy imports happen inside ``run`` so that ``errp-irl --help`` stays fast.
"""
