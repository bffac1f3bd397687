"""pyproject.toml's metadata as setuptools reads it, with its deprecation warnings as errors.

The table form ``license = {text = ...}`` is deprecated (PEP 639): setuptools warned at every
install and refuses it from 2027-02-18. The SPDX expression string is what it wants.
"""

import warnings
from pathlib import Path

import pytest

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def test_license_is_an_spdx_expression_string():
    from setuptools.config.pyprojecttoml import load_file

    project = load_file(PYPROJECT)["project"]
    assert isinstance(project["license"], str), "use the SPDX string form, not a table"
    licenses = pytest.importorskip("packaging.licenses")
    assert licenses.canonicalize_license_expression(project["license"]) == project["license"]


def test_setuptools_reads_the_metadata_without_a_deprecation_warning():
    from setuptools.config.pyprojecttoml import read_configuration

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        config = read_configuration(PYPROJECT)
    assert config["project"]["license"] == "LicenseRef-Proprietary"
