"""One module per subcommand of ``collision-testbed``: ``add(sub)`` builds its parser, ``command(args)`` runs it."""

__all__: list[str] = []  # the modules themselves; each names its add and command
