"""armctl subcommands, one module each."""
