"""The `pvswarm` command line: one subcommand module per capability."""
