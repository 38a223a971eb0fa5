"""One module per ``warp-physdiff`` subcommand; each defines ``register(subparsers)``."""
