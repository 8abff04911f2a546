"""The command line: `dodeca-sitl [run] ...` and its subcommands (see `sitl/commands/`).

Arguments are parsed here only. Errors a user can fix (a bad parameter file, a bad option) print
one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from sitl.errors import ParamError, SitlError

# (name, module under sitl.app.commands). The first is the default command. Keep one line each.
COMMANDS: tuple[tuple[str, str], ...] = (
    ("run", "run"),  # the MAVLink runner (issue 4)
    ("demo", "demo"),
    ("bench", "bench"),
    ("step-response", "step_response"),
    ("failures", "failures"),
    ("info", "info"),
    ("export", "export"),
    ("plot", "plot"),
    ("replay", "replay"),
    ("rerun", "rerun"),
    ("fuzz", "fuzz"),  # hostile packets over UDP (issue 6)
    ("soak", "soak"),  # a long run under a scripted client (issue 6)
    ("swarm", "swarm"),  # K vehicles at once, one `run -I i` each (issue 16)
    ("joystick", "joystick"),  # a USB joystick or gamepad as the sticks (issue 18)
    ("campaign", "campaign"),  # many headless flights on dask.distributed (issue 17)
)


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dodeca-sitl",
        description="Software-in-the-loop simulator of a passenger coaxial dodeca-copter. "
        "Without a subcommand it runs `run`.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS:
        module = importlib.import_module(f"sitl.app.commands.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    names = {name for name, _ in COMMANDS}
    if not args_list or (args_list[0] not in names and args_list[0] not in ("-h", "--help")):
        args_list.insert(0, COMMANDS[0][0])
    parser = _build_parser()
    args = parser.parse_args(args_list)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        return int(args._module.run(args))
    except ParamError as exc:
        print(f"dodeca-sitl: parameter error: {exc}", file=sys.stderr)
        return 2
    except SitlError as exc:
        print(f"dodeca-sitl: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `dodeca-sitl info LOG | head`: the reader left, nothing is wrong
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
