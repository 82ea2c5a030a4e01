"""The root command group and the error handling every command shares."""

from __future__ import annotations

import functools
import sys

import click

from flexrun.errors import ConfigError, FlexrunError, StoreError, SweepChanged
from flexrun.version import __version__

__all__ = ["main", "handle_errors", "EXIT_CONFIG", "EXIT_FAILED"]

#: Bad input: a config, an override, a file that cannot be read.
EXIT_CONFIG = 2
#: A run (or a comparison) failed.
EXIT_FAILED = 1


def handle_errors(fn):
    """Turn flexrun's typed errors into one-line messages and exit codes (no traceback)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (ConfigError, StoreError, SweepChanged) as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(EXIT_CONFIG)
        except FlexrunError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(EXIT_FAILED)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)
    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="flexrun")
def main() -> None:
    """flexrun: batch simulation of planar manipulators with flexible links and joints."""
