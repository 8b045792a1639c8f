"""``granimpact cache list|clear|path``: the bed cache (settled beds reused across runs)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .common import CACHE_DIR_HELP, JSON_HELP, console, emit

app = typer.Typer(help="The bed cache: settled beds, one file per bed key (bed-KEY.h5).",
                  no_args_is_help=True)


def _entries(cache_dir: Optional[Path]) -> tuple[Path, list[dict]]:
    from ..io.bedfile import bed_info, default_cache_dir

    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    files = sorted(folder.glob("bed-*.h5")) if folder.is_dir() else []
    return folder, [bed_info(p) for p in files]


def _stale(info: dict) -> bool:
    from .._util.provenance import ENGINE_VERSION

    return info["error"] is not None or info["engine_version"] != ENGINE_VERSION


@app.command("path")
def path_cmd(
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help=CACHE_DIR_HELP),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Print the bed cache folder ($GRANIMPACT_CACHE, else ~/.cache/granimpact/beds)."""
    from ..io.bedfile import default_cache_dir

    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    if as_json:
        emit({"cache_dir": str(folder), "exists": folder.is_dir()}, True)
    else:
        print(folder)


@app.command("list")
def list_cmd(
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help=CACHE_DIR_HELP),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """List the cached beds: key, grains, size [bytes], created (UTC), the granimpact and
    engine versions that settled them, and whether they are stale (settled by another engine
    version, or unreadable: never reused)."""
    from .._util.provenance import ENGINE_VERSION

    folder, beds = _entries(cache_dir)
    for b in beds:
        b["stale"] = _stale(b)
    summary = {"cache_dir": str(folder), "count": len(beds), "size": sum(b["size"] for b in beds),
               "engine_version": ENGINE_VERSION, "beds": beds,
               "units": {"size": "bytes", "created": "UTC, ISO 8601"}}
    if as_json:
        emit(summary, True)
        return
    from rich.table import Table

    table = Table(title=f"{folder}: {len(beds)} beds, {summary['size'] / 1e6:.1f} MB")
    for col in ("key", "grains", "size [MB]", "created (UTC)", "granimpact", "engine", "stale"):
        table.add_column(col)
    for b in beds:
        table.add_row(str(b["key"] or Path(b["path"]).name), str(b["grains"]),
                      f"{b['size'] / 1e6:.2f}", b["created"], str(b["granimpact"]),
                      str(b["engine_version"]), "yes" if b["stale"] else "")
    console.print(table)


@app.command("clear")
def clear_cmd(
    cache_dir: Optional[Path] = typer.Option(None, "--cache-dir", help=CACHE_DIR_HELP),
    stale: bool = typer.Option(False, "--stale", help="remove only the stale beds (another engine version, or unreadable)"),
    yes: bool = typer.Option(False, "--yes", help="really remove them (without it nothing is removed and the command exits 2)"),
    as_json: bool = typer.Option(False, "--json", help=JSON_HELP),
):
    """Remove cached beds (all, or only the stale ones with --stale); needs --yes."""
    from ..errors import InputError

    folder, beds = _entries(cache_dir)
    doomed = [b for b in beds if _stale(b)] if stale else beds
    if not yes:
        raise InputError(f"--yes: cache clear would remove {len(doomed)} beds from {folder}; "
                         "pass --yes to remove them")
    for b in doomed:
        Path(b["path"]).unlink(missing_ok=True)
    summary = {"cache_dir": str(folder), "removed": len(doomed), "size": sum(b["size"] for b in doomed),
               "kept": len(beds) - len(doomed), "units": {"size": "bytes"}}
    if as_json:
        emit(summary, True)
    else:
        console.print(f"removed {len(doomed)} beds ({summary['size'] / 1e6:.1f} MB) from {folder}")
