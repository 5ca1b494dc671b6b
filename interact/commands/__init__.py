"""One module per ``interact`` subcommand; each exposes ``register(subparsers)``."""
