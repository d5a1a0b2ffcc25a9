"""One source for what the config fields mean: the schema, configs/schema.json and
docs/configuration.md."""

import json

import jsonschema
import pytest
import yaml
from conftest import ROOT
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.config import ExperimentConfig
from clhbvs.config_docs import SCHEMA_DIALECT, field_rows, json_schema, markdown_table


def _properties(schema: dict):
    for name, model in [("ExperimentConfig", schema), *schema["$defs"].items()]:
        for field, prop in model.get("properties", {}).items():
            yield name, field, prop


def test_every_field_has_a_description_and_its_own_name_as_title():
    schema = json_schema(ExperimentConfig)
    assert schema["$schema"] == SCHEMA_DIALECT
    props = list(_properties(schema))
    assert len(props) > 100
    for model, field, prop in props:
        assert prop.get("description"), f"{model}.{field}"
        assert prop["title"] == field
    rows = field_rows(ExperimentConfig)
    assert len(rows) > 90 and all(m.model_fields[f].description for _, m, f, _, _ in rows)
    # every kind's options are listed once, with the kinds that have them
    kinds = {p: k for p, _, _, _, k in rows if p.startswith("estimator.")}
    assert kinds["estimator.kappa"] == ["composite", "ml", "bundle"]
    assert kinds["estimator.ml_points"] == ["ml", "bundle"]
    assert kinds["estimator.bundle_start_s"] == ["bundle"]
    assert sorted(kinds["estimator.kind"]) == ["bundle", "composite", "fixed", "gradient", "ml"]


def test_a_config_may_extend_another_in_its_schema():
    schema = json_schema(ExperimentConfig)
    assert "extends" in schema["properties"] and "required" not in json.dumps(schema)


def test_shipped_schema_file_and_docs_table_are_generated():
    runner = CliRunner()
    out = runner.invoke(app, ["config", "schema"]).output
    assert json.loads(out) == json.loads((ROOT / "configs" / "schema.json").read_text())
    doc = (ROOT / "docs" / "configuration.md").read_text()
    block = doc.split("<!-- config-table:begin -->\n")[1].split("<!-- config-table:end -->")[0]
    assert (
        block == markdown_table(ExperimentConfig) == runner.invoke(app, ["config", "table"]).output
    )


@pytest.mark.parametrize("path", sorted((ROOT / "configs").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_configs_validate_against_the_schema_and_point_at_it(path):
    text = path.read_text()
    assert text.startswith("# yaml-language-server: $schema=schema.json\n")
    schema = json.loads((ROOT / "configs" / "schema.json").read_text())
    jsonschema.validate(yaml.safe_load(text), schema)  # an independent validator


def test_schema_rejects_what_the_config_rejects():
    schema = json.loads((ROOT / "configs" / "schema.json").read_text())
    bad = yaml.safe_load((ROOT / "configs" / "paper.yaml").read_text())
    bad["camera"]["pixel_noise_std_px"] = -1.0
    with pytest.raises(jsonschema.ValidationError, match="pixel_noise_std_px|minimum"):
        jsonschema.validate(bad, schema)
    bad = yaml.safe_load((ROOT / "configs" / "paper.yaml").read_text())
    bad["estimator"]["no_such_field"] = 1
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)
