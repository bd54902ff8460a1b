"""Subcommands of ``pft`` that belong to the learner (see :mod:`learner.cli`)."""
