"""One module per ``pdmp`` command: ``NAME``, ``HELP``, ``add_arguments(parser)``, ``run(args)``."""
