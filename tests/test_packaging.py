"""The package's metadata: what every install reads first."""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_license_is_an_spdx_string_with_its_file():
    """A license table (``{text = ...}``) makes setuptools >= 77 print ~50 lines of deprecation
    warnings on every install; an SPDX string and ``license-files`` print none."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    meta = project["project"]
    assert meta["license"] == "MIT"
    for name in meta["license-files"]:
        assert "MIT License" in (ROOT / name).read_text()
    requires = project["build-system"]["requires"]
    assert any(r.replace(" ", "").startswith("setuptools>=77") for r in requires), requires
