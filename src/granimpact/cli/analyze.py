"""CLI for granimpact analyze (placeholder, filled by its issue)."""

import typer

app = typer.Typer(help="analyze commands.", no_args_is_help=True)
