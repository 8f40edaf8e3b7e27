"""`anyorder view`: the interactive 3D page (its data, and rendered in headless Chromium) and the steps picture."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from anyorder.cli import main
from anyorder.scene import PALETTE

ITEMS = {"units": "mm", "items": [{"id": "a", "source": "box:100,80,60"}, {"id": "b", "source": "box:90,70,50"},
                                  {"id": "c", "source": "box:120,60,40"}]}


@pytest.fixture(scope="module")
def certificate(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("view")
    items = folder / "items.json"
    items.write_text(json.dumps(ITEMS))
    cert = folder / "cert.json"
    assert main(["certify", str(items), "-o", str(cert), "--quiet", "--container", "small-mailer"]) == 0
    return cert


def _page_data(path: Path) -> dict:
    match = re.search(r"const DATA = (\{.*?\});\n", path.read_text())
    assert match
    return json.loads(match.group(1).replace("<\\/", "</"))


def test_view_page_holds_the_placements_in_arrival_order(certificate, tmp_path, capsys):
    page = tmp_path / "view.html"
    assert main(["view", str(certificate), "-o", str(page), "--order", "c,a,b"]) == 0
    data = _page_data(page)
    capsys.readouterr()
    assert main(["pack", str(certificate), "--order", "c,a,b", "--json"]) == 0
    actions = [a for a in json.loads(capsys.readouterr().out)["actions"] if a["action"] == "place"]
    assert [it["id"] for it in data["items"]] == [a["item"] for a in actions]
    assert data["labels"] == [f"{k}. place {a['item']}" for k, a in enumerate(actions, start=1)]
    for item, action in zip(data["items"], actions):
        points = np.asarray(item["p"]).reshape(-1, 3)
        lo, hi = points.min(axis=0), points.max(axis=0)
        # a box's own frame is its centre, so the placement's position is the middle of its drawn triangles
        assert np.allclose((lo + hi) / 2, action["position"], atol=2e-4)
    assert data["container"]["size"] == [0.2, 0.15, 0.08]
    assert main(["view", str(certificate), "-o", str(page)]) == 2  # never overwritten
    assert "already exists" in capsys.readouterr().err


def test_view_steps_picture_and_bad_names(certificate, tmp_path, capsys):
    png = tmp_path / "steps.png"
    assert main(["view", str(certificate), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["view", str(certificate), "-o", str(tmp_path / "v.pdf")]) == 2
    assert "must end in .html or .png" in capsys.readouterr().err
    assert main(["view", str(certificate), "-o", str(tmp_path / "v.html"), "--order", "a,b"]) == 2
    assert "misses item 'c'" in capsys.readouterr().err


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def _headless(browser: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([browser, "--headless=new", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                           "--use-angle=swiftshader", "--window-size=900,650", "--virtual-time-budget=4000", *args],
                          capture_output=True, text=True, timeout=180)


def _has_colour(image: np.ndarray, rgb: tuple[int, int, int]) -> float:
    """Share of pixels whose hue matches ``rgb`` (any shade): the item drawn in its colour."""
    pixels = image[:, :, :3].reshape(-1, 3).astype(float)
    target = np.asarray(rgb, dtype=float) / 255.0
    bright = pixels.max(axis=1) > 0.15
    unit = pixels / np.maximum(np.linalg.norm(pixels, axis=1, keepdims=True), 1e-9)
    close = unit @ (target / np.linalg.norm(target)) > 0.995
    return float((close & bright & (np.ptp(pixels, axis=1) > 0.25)).mean())


@pytest.mark.slow
def test_view_page_renders_in_headless_chromium(certificate, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("no Chromium here (apt-get install chromium)")
    page = tmp_path / "view.html"
    assert main(["view", str(certificate), "-o", str(page), "--order", "a,b,c"]) == 0
    order = [it["id"] for it in _page_data(page)["items"]]
    dom = _headless(browser, "--dump-dom", f"{page.as_uri()}#step=1").stdout
    status = re.search(r'<span id="status"([^>]*)>([^<]*)<', dom)
    assert status, dom[-2000:]
    assert 'data-ready="1"' in status.group(1) and 'data-webgl="1"' in status.group(1)
    assert status.group(2) == f"step 1 of 3: 1. place {order[0]}"
    shares = []
    for step in (1, 3):
        shot = tmp_path / f"step{step}.png"
        _headless(browser, f"--screenshot={shot}", f"{page.as_uri()}#step={step}")
        image = mpimg.imread(shot)
        assert image.shape[:2] == (650, 900)
        shares.append([_has_colour(image, PALETTE[k]) for k in range(3)])
    first, last = shares
    assert first[0] > 0.005 and first[2] < 0.001, first  # step 1: only the first item is drawn
    assert all(s > 0.005 for s in last), last            # step 3: all three
