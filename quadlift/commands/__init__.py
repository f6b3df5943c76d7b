"""Subcommands of the quadlift CLI, one module each (see quadlift.cli)."""
