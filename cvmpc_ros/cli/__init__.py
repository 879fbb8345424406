"""The ``cvmpc`` command: thin subcommands over the core."""
