"""The `redbot-hil` command line: one entry point, one subcommand per role or tool."""
