"""``lasermap config show``: the effective configuration of a pipeline."""

from __future__ import annotations

import typer

config_app = typer.Typer(help="Inspect configuration.", no_args_is_help=True)


@config_app.command("show")
def show(
    pipeline: str | None = typer.Option(
        None, "--pipeline", "-p", help="Pipeline file or name (default: backpack)."
    ),
    assignments: list[str] | None = typer.Option(
        None,
        "--set",
        metavar="SECTION.KEY=VALUE",
        help="Override one parameter, as `lasermap run --set` does (repeatable).",
    ),
) -> None:
    """Print every stage's effective parameters (defaults + the pipeline's overrides + --set)
    as YAML: what `lasermap run` with the same options would use.

    Example:

        lasermap config show --pipeline profiler_only --set slam2d.allow_partial=true
    """
    import yaml

    from lasermap_cli.pipeline import load_pipeline, parse_overrides

    spec = load_pipeline(pipeline, parse_overrides(assignments))
    typer.echo(
        yaml.safe_dump(spec.effective_config(), sort_keys=False, allow_unicode=True),
        nl=False,
    )
