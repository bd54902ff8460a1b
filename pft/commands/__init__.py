"""The subcommands of ``pft``: one module each, with ``add_arguments(parser)`` and ``run(args)``."""
