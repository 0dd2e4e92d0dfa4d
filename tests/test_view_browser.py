"""The web view in a real browser: `mortar demo --view` flies a five-brick wall in the SITL
mock while Debian's Chromium (driven by playwright, never its own browser download) watches
the page; every vehicle is shown, the wall fills in brick by brick, the placed slots in the
DOM match the mock's world report, and the verdict appears.  Screenshots go to tmp_path."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ROOT = Path(__file__).resolve().parent.parent
SPEEDUP = 10

pytestmark = [
    pytest.mark.skipif(not Path(CHROMIUM).exists(),
                       reason=f"{CHROMIUM} not installed (Debian: apt-get install chromium; "
                              ".ci/run installs it)"),
]


def small_mission(tmp_path: Path) -> Path:
    """paper_mission1's field and team with a five-brick, two-layer wall."""
    text = (ROOT / "configs" / "missions" / "paper_mission1.yaml").read_text()
    text = text.split("# Why the paper")[0].replace("name: paper_mission1", "name: view_test")
    text = re.sub(r"  layers:.*?\nteam:",
                  "  layers:\n    - [green, red, red]\n    - [red, green]\nteam:", text, flags=re.S)
    text = text.replace("../agents/", str(ROOT / "configs" / "agents") + "/")
    path = tmp_path / "view_test.yaml"
    path.write_text(text)
    return path


class Mortar:
    """A mortar command in a subprocess, its output collected line by line."""

    def __init__(self, args: list[str], cwd: Path):
        self.lines: list[str] = []
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mortar", *args], stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, env=env, cwd=str(cwd))
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, pattern: str, timeout: float) -> re.Match:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            if self.proc.poll() is not None and not any(re.search(pattern, x)
                                                        for x in self.lines):
                break
            time.sleep(0.05)
        raise AssertionError(f"no line matching {pattern!r}; output:\n" + "\n".join(self.lines))

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)        # ends the linger, as Ctrl-C does
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


def test_the_page_shows_the_team_the_wall_filling_in_and_the_verdict(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright not installed")
    mission, out = small_mission(tmp_path), tmp_path / "demo"
    demo = Mortar(["demo", str(mission), "-o", str(out), "--speedup", str(SPEEDUP),
                   "--view", "127.0.0.1:0", "--view-linger", "300", "--quiet"], tmp_path)
    try:
        url = demo.wait_line(r"view: (http://127\.0\.0\.1:\d+/)", 120).group(1)
        with sync_api.sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(
                str(tmp_path / "chromium-profile"), executable_path=CHROMIUM, args=ARGS,
                headless=True, viewport={"width": 1400, "height": 1100})
            try:
                page = ctx.new_page()
                page.goto(url)
                page.wait_for_selector("#vehicles tbody tr.vehicle", timeout=60_000)
                # every vehicle of the team: in the table, and on the map once it has a position
                page.wait_for_function(
                    "document.querySelectorAll('#map g.vehicle').length === 3", timeout=120_000)
                agents = sorted(page.eval_on_selector_all(
                    "#map g.vehicle", "els => els.map(e => e.dataset.agent)"))
                assert agents == ["uav1", "uav2", "ugv1"]
                assert sorted(page.eval_on_selector_all(
                    "#vehicles tr.vehicle", "els => els.map(e => e.dataset.agent)")) == agents
                assert page.locator("#wall rect.slot").count() == 5
                page.screenshot(path=str(tmp_path / "view-start.png"), full_page=True)
                seen: list[int] = []
                mid_shot = False
                end = time.monotonic() + 400
                while time.monotonic() < end:
                    placed = page.locator("#wall rect.slot[data-state=placed]").count()
                    if not seen or placed != seen[-1]:
                        seen.append(placed)
                    if 0 < placed < 5 and not mid_shot:
                        page.screenshot(path=str(tmp_path / "view-mid.png"), full_page=True)
                        mid_shot = True
                    if page.locator("#verdict").is_visible():
                        break
                    page.wait_for_timeout(200)
                assert page.locator("#verdict").is_visible(), "no verdict; placed counts seen " \
                                                              f"{seen}; output:\n" + \
                                                              "\n".join(demo.lines)
                page.wait_for_timeout(500)
                page.screenshot(path=str(tmp_path / "view-end.png"), full_page=True)
                verdict = page.locator("#verdict").text_content()
                placed_dom = page.locator("#wall rect.slot[data-state=placed]").count()
                world_dom = page.locator("#world-placed").text_content()
            finally:
                ctx.close()
        demo.wait_line(r"demo OK: the wall is right", 60)
        world = json.loads((out / "world.json").read_text())
        placed_world = sum(1 for s in world["slots"] if s["placed"])
        assert world["ok"] and placed_world == 5
        assert placed_dom == placed_world == int(world_dom)
        assert verdict == "the wall is right: 5/5 bricks placed"
        # the wall filled in as bricks were placed: counts only grew, with steps between
        assert seen == sorted(seen) and seen[-1] == 5, seen
        assert any(0 < n < 5 for n in seen), f"never saw a part-built wall: {seen}"
        for name in ("view-start.png", "view-mid.png", "view-end.png"):
            assert (tmp_path / name).stat().st_size > 10_000, name
    finally:
        code = demo.stop()
    assert code == 0, "\n".join(demo.lines)
    check_replay(sync_api, out, tmp_path, placed_world)


def check_replay(sync_api, run_dir: Path, tmp_path: Path, placed: int) -> None:
    """`mortar view RUN_DIR`: the same page with a time slider; the start shows an empty
    wall and no verdict, the end the full wall and the verdict."""
    view = Mortar(["view", str(run_dir), "--view", "127.0.0.1:0", "--view-linger", "300"],
                  tmp_path)
    try:
        url = view.wait_line(r"view: (http://127\.0\.0\.1:\d+/)", 60).group(1)
        with sync_api.sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(
                str(tmp_path / "chromium-profile-replay"), executable_path=CHROMIUM, args=ARGS,
                headless=True, viewport={"width": 1400, "height": 1100})
            try:
                page = ctx.new_page()
                page.goto(url)
                page.wait_for_selector("#replay #slider", state="visible", timeout=30_000)
                page.wait_for_selector("#verdict", state="visible", timeout=30_000)
                assert page.locator("#mode").text_content() == "replay"
                assert page.locator("#wall rect.slot[data-state=placed]").count() == placed

                def slide(value: str) -> None:
                    page.eval_on_selector("#slider", "(el, v) => { el.value = v; "
                                          "el.dispatchEvent(new Event('input')); }", value)

                slide("0")
                page.wait_for_function("document.querySelectorAll("
                                       "'#wall rect.slot[data-state=placed]').length === 0",
                                       timeout=30_000)
                assert not page.locator("#verdict").is_visible()
                page.screenshot(path=str(tmp_path / "view-replay-start.png"), full_page=True)
                slide(page.eval_on_selector("#slider", "el => el.max"))
                page.wait_for_selector("#verdict", state="visible", timeout=30_000)
                assert page.locator("#wall rect.slot[data-state=placed]").count() == placed
                page.screenshot(path=str(tmp_path / "view-replay-end.png"), full_page=True)
            finally:
                ctx.close()
    finally:
        code = view.stop()
    assert code == 0, "\n".join(view.lines)
