"""``lasermap config show``: the effective configuration of a pipeline."""

from __future__ import annotations

import typer

config_app = typer.Typer(help="Inspect configuration.", no_args_is_help=True)


@config_app.command("show")
def show(
    pipeline: str | None = typer.Option(
        None, "--pipeline", "-p", help="Pipeline file or name (default: backpack)."
    ),
) -> None:
    """Print every stage's effective parameters (defaults + the pipeline's overrides) as YAML.

    Example:

        lasermap config show --pipeline profiler_only
    """
    import yaml

    from lasermap_cli.pipeline import load_pipeline

    typer.echo(
        yaml.safe_dump(
            load_pipeline(pipeline).effective_config(), sort_keys=False, allow_unicode=True
        ),
        nl=False,
    )
