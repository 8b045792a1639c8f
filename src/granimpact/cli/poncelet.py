"""CLI for granimpact poncelet (placeholder, filled by its issue)."""

import typer

app = typer.Typer(help="poncelet commands.", no_args_is_help=True)
