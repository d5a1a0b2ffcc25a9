"""The docs as a reader meets them: a short README, links that resolve, a citation file."""

import re

import pytest
import yaml
from conftest import ROOT

DOCS = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_the_readme_is_read_in_two_minutes():
    assert (ROOT / "README.md").stat().st_size <= 10_000


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_relative_link_of_the_docs_resolves(doc):
    targets = [t for t in LINK.findall(doc.read_text(encoding="utf-8")) if "://" not in t]
    missing = [t for t in targets if not (doc.parent / t.split("#")[0]).exists()]
    assert not missing, f"{doc.name}: {missing}"


def test_every_doc_is_reachable_from_the_readme():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    linked = {(ROOT / t).resolve() for t in LINK.findall(readme) if "://" not in t}
    assert {d.resolve() for d in DOCS[1:]} <= linked


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_the_docs_speak_of_the_software_not_of_its_development(doc):
    text = doc.read_text(encoding="utf-8")
    for phrase in (r"\bthis session\b", r"\bissue \d+", r"\bbefore issue\b", r"earlier headline"):
        assert not re.search(phrase, text, re.I), f"{doc.name}: {phrase}"


def test_the_citation_file_names_the_software_and_the_paper():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software" and cff["authors"]
    (paper,) = cff["references"]
    assert paper["title"].startswith("Homography-Based Adaptive Robot Visual Tracking")
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("MIT License")
