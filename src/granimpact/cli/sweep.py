"""CLI for sweeps and the paper's studies (placeholder, filled by its issue)."""

import typer


def register(app: typer.Typer) -> None:
    pass
