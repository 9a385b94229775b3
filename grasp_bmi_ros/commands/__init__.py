"""Subcommands of ``grasp-bmi``; each module has ``register(subparsers)``."""
