"""Shared test fixtures. Tests that need ../shared skip with a message when it is absent."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
UR10E_DATA = SHARED / "datasets" / "ur10e"


@pytest.fixture(scope="session")
def ur10e_data() -> Path:
    """The paper's real UR10e logs (../shared/datasets/ur10e), or skip."""
    if not UR10E_DATA.is_dir():
        pytest.skip(f"{UR10E_DATA} not found: the real UR10e logs are needed for this test")
    return UR10E_DATA


@pytest.fixture(scope="session")
def screenshot():
    """``screenshot(html_path, out_png) -> grey image (2000 x 1200, float)``: the page rendered
    in headless Chromium; skips when Chromium is not installed."""
    import shutil
    import subprocess

    import numpy as np

    exe = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    if exe is None:
        pytest.skip("Chromium is not installed (apt-get install chromium): cannot render the report")

    def render(html: Path, shot: Path):
        from PIL import Image

        proc = subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu", f"--screenshot={shot}",
                               "--window-size=1200,2000", "--hide-scrollbars", Path(html).resolve().as_uri()],
                              capture_output=True, text=True, timeout=120)
        assert shot.exists(), proc.stderr[-2000:]
        return np.asarray(Image.open(shot).convert("L"), float)

    return render


def assert_not_blank(img) -> None:
    """A rendered report page: text, tables and at least one figure, so a good share of it is
    not white."""
    assert img.shape == (2000, 1200)
    assert img.std() > 20.0, "screenshot looks blank"
    assert (img < 200).mean() > 0.02
