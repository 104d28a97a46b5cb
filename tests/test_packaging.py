"""What the package says about itself agrees: version, license, citation, constraints."""

from __future__ import annotations

import re
import tomllib
from importlib.metadata import version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_version_license_and_citation_agree():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["version"] == version("aphi")
    assert project["license"] == "MIT"
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    cff = (ROOT / "CITATION.cff").read_text()
    assert re.search(r'^version: "([^"]+)"$', cff, re.M).group(1) == project["version"]
    assert re.search(r"^license: (\S+)$", cff, re.M).group(1) == project["license"]
    assert 'title: "Aerial physical interaction via IDA-PBC"' in cff


def test_the_constraints_pin_every_dependency_the_install_names():
    """CI installs against constraints.txt: each direct dependency (and the extras) is pinned
    there to one version."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, _, ver = line.partition("==")
            assert ver, line
            pins[re.sub(r"[-_.]+", "-", name).lower()] = ver
    wanted = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        wanted += extra
    for req in wanted:
        name = re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9_.-]+", req).group(0)).lower()
        assert name in pins, req


def test_the_readme_python_block_runs_as_printed(tmp_path, monkeypatch):
    """The README's Python API example, verbatim: the controller's input at the given state,
    and a simulated hover with the paper's push."""
    import numpy as np

    text = (ROOT / "README.md").read_text()
    (block,) = re.findall(r"```python\n(.*?)```", text, re.S)
    monkeypatch.chdir(tmp_path)
    env: dict = {}
    exec(compile(block, "README.md", "exec"), env)
    u, log = env["u"], env["log"]
    assert u.shape == (4,) and np.all(np.isfinite(u))
    assert log["w_ext"][:, 2].max() > 2.9                      # the 3 N push is in the log
    assert (ROOT / "constraints.txt").is_file() and "-c constraints.txt" in \
        (ROOT / ".ci" / "run").read_text() and "-c constraints.txt" in text


def test_the_package_is_marked_typed_and_ships_the_marker():
    """PEP 561: ``py.typed`` beside the package, and listed in its package data so that a
    wheel carries it (type checkers of a user's code then read aphi's annotations)."""
    from importlib import resources

    assert resources.files("aphi").joinpath("py.typed").is_file()
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "py.typed" in data["package-data"]["aphi"]
