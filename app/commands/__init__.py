"""One module per ``sglafollow`` subcommand.

Each module exposes ``register(subparsers) -> None`` which adds its parser and sets
``func=<callable(args) -> int>`` as the parser default. :mod:`app.cli` lists the modules
in :data:`app.cli.COMMAND_MODULES`.
"""
