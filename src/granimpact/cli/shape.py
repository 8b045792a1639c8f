"""CLI for granimpact shape (placeholder, filled by its issue)."""

import typer

app = typer.Typer(help="shape commands.", no_args_is_help=True)
