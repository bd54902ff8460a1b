"""Subcommands of ``pft`` that belong to the executor (see :mod:`learner.cli`)."""
