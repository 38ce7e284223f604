"""The ``ltlshield`` command line: a click group whose subcommands live in ``ltlshield.commands``.

Subcommands are imported lazily, so ``ltlshield parse`` never pays for numpy or scipy and
``ltlshield synth`` starts fast. User errors (``UserError``) and usage errors print one line
on stderr and exit with status 2; unexpected failures print one line and exit with status 1 (set
``LTLSHIELD_DEBUG=1`` for the traceback).
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import os
import sys

import click

from ltlshield.errors import UserError

# command name -> (module under ltlshield.commands, attribute, one-line help)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "parse": (
        "parse",
        "command",
        "Parse a spec file or formula; print it normalized and classified.",
    ),
    "translate": ("translate", "command", "Translate a safety formula into a minimal monitor."),
    "synth": (
        "synth",
        "command",
        "Synthesize a shield from a spec and an MDP (counts.json or a known model).",
    ),
    "show": ("show", "command", "Summarize a shield.json file."),
    "dot": ("dot", "command", "Print a shield's automaton (or product) as Graphviz DOT."),
    "export-prism": ("export_prism", "command", "Write an MDP or product in Storm/PRISM format."),
    "gridworld": ("gridworld", "group", "The Grid-world case study: export, train, compare."),
    "gym": ("gym", "group", "Shield Gymnasium envs through adapters (FrozenLake, MiniGrid)."),
}


class LazyGroup(click.Group):
    """A group that imports a subcommand's module only when that subcommand runs."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        entry = COMMANDS.get(cmd_name)
        if entry is None:
            return None
        module_name, attr, _ = entry
        module = importlib.import_module(f"ltlshield.commands.{module_name}")
        cmd = getattr(module, attr)
        assert isinstance(cmd, click.Command)
        return cmd

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, help_text) for name, (_, _, help_text) in COMMANDS.items()]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="ltlshield")
def app() -> None:
    """ltlshield: safety shields for RL agents from LTL specifications and learned MDPs."""


def usage_line(err: click.UsageError) -> str:
    """A usage error as one line, with where to find help (DESIGN.md: one-line reasons)."""
    message = " ".join(err.format_message().split())
    if err.ctx is not None:
        message += f" (see '{err.ctx.command_path} --help')"
    return message


def _stdout_failed(err: OSError) -> int:
    """Standard output cannot be written (a full disk, /dev/full): one line, exit status 1."""
    with contextlib.suppress(OSError, ValueError):  # silence the flush at interpreter exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    click.echo(f"ltlshield: error: cannot write the output: {err.strerror or err}", err=True)
    return 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    try:
        app.main(args=argv, prog_name="ltlshield", standalone_mode=False)
    except UserError as err:
        click.echo(f"ltlshield: error: {err}", err=True)
        return err.exit_code
    except click.exceptions.Abort:
        click.echo("ltlshield: aborted", err=True)
        return 1
    except click.exceptions.Exit as exit_:
        return int(exit_.exit_code)
    except click.UsageError as err:
        if type(err).__name__ == "NoArgsIsHelpError":  # a bare group: show its help
            err.show()
            return err.exit_code
        click.echo(f"ltlshield: error: {usage_line(err)}", err=True)
        return err.exit_code
    except click.ClickException as err:
        click.echo(f"ltlshield: error: {err.format_message()}", err=True)
        return err.exit_code
    except KeyboardInterrupt:
        click.echo("ltlshield: interrupted", err=True)
        return 130
    except BrokenPipeError:
        return 0
    except OSError as err:
        if err.errno in (errno.ENOSPC, errno.EIO, errno.EDQUOT, errno.EFBIG):
            return _stdout_failed(err)
        if os.environ.get("LTLSHIELD_DEBUG"):
            raise
        click.echo(f"ltlshield: internal error: {type(err).__name__}: {err}", err=True)
        return 1
    except Exception as err:  # a bug, not bad input: one line unless debugging
        if os.environ.get("LTLSHIELD_DEBUG"):
            raise
        click.echo(
            f"ltlshield: internal error: {type(err).__name__}: {err} "
            "(set LTLSHIELD_DEBUG=1 for the traceback)",
            err=True,
        )
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
