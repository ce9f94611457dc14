"""One module per ``errp-irl`` sub-command.

Each module defines ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args)``, which
returns the exit status, its result as a dict (success), or ``(status, dict)``; the dict is
what ``--json`` prints on stdout (everything a command prints goes to stderr then). ``-v``,
``-q`` and ``--json`` are added to every sub-command by :mod:`app.cli`. Heavy imports happen
inside ``run`` so that ``errp-irl --help`` stays fast.
"""
