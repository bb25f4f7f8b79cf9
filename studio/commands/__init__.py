"""The `studio` subcommands, one module each; every module has `register(subparsers)`."""
