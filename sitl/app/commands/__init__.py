"""Subcommands of `dodeca-sitl`: one module each, with `HELP`, `add_arguments(parser)` and `run(args) -> int`.

`sitl.app.cli` lists them in `COMMANDS`; a module is imported only when its command runs.
"""
