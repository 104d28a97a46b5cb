"""Shared test helpers: independent physics written with numpy/scipy, random configurations."""

from __future__ import annotations

import shutil
import subprocess
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aphi.config import AphiConfig, IdaPbcConfig, Remark1Warning


@pytest.fixture(autouse=True)
def _no_3d_animation(monkeypatch: pytest.MonkeyPatch) -> None:
    """The experiments' 3D animation (MuJoCo's renderer, about 10 s a run) is left out of the
    runs of the tests (``APHI_ANIMATION_3D=0``); the tests of the animation turn it back on."""
    monkeypatch.setenv("APHI_ANIMATION_3D", "0")


def rot(eta: np.ndarray) -> np.ndarray:
    """Body -> world, R = Rz(psi) Ry(theta) Rx(phi), from scipy (independent of aphi)."""
    return Rotation.from_euler("ZYX", [eta[2], eta[1], eta[0]]).as_matrix()


def newton_euler(u, w_ext, R, omega, m, g, J):
    """Physical plant (6)-(7) written out: returns (p_ddot world, omega_dot body)."""
    e3 = np.array([0.0, 0.0, 1.0])
    p_dd = (-u[0] * R @ e3 + m * g * e3 + w_ext[:3]) / m
    w_dot = np.linalg.solve(J, -np.cross(omega, J @ omega) + u[1:] + w_ext[3:])
    return p_dd, w_dot


def random_spd(rng: np.random.Generator, lo: float, hi: float, diag: bool = False) -> np.ndarray:
    ev = rng.uniform(lo, hi, 3)
    if diag:
        return np.diag(ev)
    Q = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
    return Q @ np.diag(ev) @ Q.T


def random_gains(rng: np.random.Generator) -> IdaPbcConfig:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", Remark1Warning)
        return IdaPbcConfig(
            m_d=float(rng.uniform(0.5, 3.0)),
            N=random_spd(rng, 0.003, 0.05),
            K_p=random_spd(rng, 0.5, 5.0),
            K_bar_R=random_spd(rng, 0.02, 0.5),
            k_d=float(rng.uniform(0.1, 5.0)),
            k_bar_T=float(rng.uniform(0.0, 3.0)),
        )


@pytest.fixture
def paper() -> AphiConfig:
    from aphi import load_config

    return load_config("paper")


@contextmanager
def immutable_folder(path: Path) -> Iterator[Path]:
    """A new folder made immutable (``chattr +i``: not even root may write or rename it);
    skips the test where the file system or the user cannot do that."""
    path.mkdir()
    if shutil.which("chattr") is None or subprocess.run(
            ["chattr", "+i", str(path)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not available here")
    try:
        yield path
    finally:
        subprocess.run(["chattr", "-i", str(path)], check=True)


_MODULE_MARKS = {"test_mujoco_agreement.py": "mujoco", "test_report_browser.py": "browser"}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The ``mujoco`` and ``browser`` markers from where a test lives or what it is called
    (a test of the MuJoCo backend has ``mujoco`` in its name); ``slow`` is set on the test."""
    for item in items:
        mark = _MODULE_MARKS.get(item.path.name)
        if mark is None and "mujoco" in item.name:
            mark = "mujoco"
        if mark is not None:
            item.add_marker(getattr(pytest.mark, mark))
