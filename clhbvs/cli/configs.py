"""``clhbvs config schema|table`` and ``clhbvs validate``."""

from __future__ import annotations

import json

import typer

from clhbvs.cli.common import ConfigArg, SetOpt, load_setup

config_app = typer.Typer(no_args_is_help=True, help="Configuration helpers.")


@config_app.command("schema")
def config_schema() -> None:
    """Print the JSON Schema of experiment configs, every field described (for editors and
    validators; configs/schema.json is this output)."""
    from clhbvs.config import ExperimentConfig
    from clhbvs.config_docs import json_schema

    typer.echo(json.dumps(json_schema(ExperimentConfig), indent=2, ensure_ascii=False))


@config_app.command("table")
def config_table() -> None:
    """Print every config field, its default and its meaning as a Markdown table (the one in
    docs/configuration.md)."""
    from clhbvs.config import ExperimentConfig
    from clhbvs.config_docs import markdown_table

    typer.echo(markdown_table(ExperimentConfig), nl=False)


def validate(config: ConfigArg, set_: SetOpt = None) -> None:
    """Run every check on CONFIG without simulating."""
    cfg, setup = load_setup(config, set_)
    typer.echo(
        f"{config}: ok ({cfg.duration_s:g} s, {cfg.estimator.kind}, d34 used "
        f"{setup.lab.d34:.4f}, true {setup.world.D[2, 3]:.4f})"
    )
