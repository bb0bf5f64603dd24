"""Subcommands of the ``openmm-sc`` command line."""
