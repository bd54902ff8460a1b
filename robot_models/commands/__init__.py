"""Subcommands of ``pft`` that belong to robot_models (see :mod:`learner.cli`)."""
