"""``report.html`` of the two-floor office (:mod:`indoormap.export.report`).

Pure-Python checks: the page is self-contained (every ``src``/``href``/``url()`` a data URI or a
fragment, no ``<link>``, no external script), names every capture and warning, escapes what it is
given, and its inline SVGs parse as XML; the overlay on the plan photo is in the photo's pixels
(the model walls, capture and track drawn at the inverse of ``pixel_to_local``, a perspective
homography here), the floor without a photo is drawn in metres with y up.

Headless Chromium (Debian's ``chromium``; skipped when absent unless ``CI=true``): the page is
loaded through the DevTools protocol over ``--remote-debugging-pipe`` (fd 3 commands, fd 4
events, NUL-terminated JSON) and every ``Runtime.exceptionThrown``, ``Runtime.consoleAPICalled``
of type error/assert and ``Log.entryAdded`` of level error (failed loads, CSP violations) counts
as a console error; a page with a deliberate JS error, a console.error and an external image
must be caught. The screenshot (``--screenshot``, 1280 x 2000) must not be blank, and the first
plan's area (its bounding box read through the protocol) must hold the drawing.

Scene "two_floor_office with a plan photo": :func:`scene.session_result` plus a 2000 x 1200 px
photo of floor 0 rendered through a known homography (85 px/m, 3 degrees, slight perspective).
"""

from __future__ import annotations

import base64
import dataclasses
import fcntl
import json
import os
import re
import select
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pytest
from shapely.geometry import LineString, Point

sys.path.insert(0, str(Path(__file__).resolve().parent))
import scene  # noqa: E402

from indoormap.export.report import MATCHED_COLOR, render_report, write_report  # noqa: E402
from indoormap.geo import apply  # noqa: E402
from indoormap.model.results import PlanSheet  # noqa: E402

SVG = "{http://www.w3.org/2000/svg}"
PHOTO_WH = (2000, 1200)
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--hide-scrollbars", "--window-size=1280,2000")


def _local_to_pixel() -> np.ndarray:
    s, a = 85.0, np.radians(3.0)
    h = np.array([[s * np.cos(a), s * np.sin(a), 150.0],
                  [s * np.sin(a), -s * np.cos(a), 1050.0],
                  [2e-6, 4e-6, 1.0]])
    return h / h[2, 2]


def _plan_photo(path: Path, floor, l2p: np.ndarray) -> None:
    img = np.full((PHOTO_WH[1], PHOTO_WH[0], 3), 248, np.uint8)

    def px(xy):
        return np.rint(apply(l2p, np.asarray(xy)[:, :2])).astype(np.int32)

    for r in floor.rooms:
        cv2.fillPoly(img, [px(r.polygon.exterior.coords)], (225, 240, 225))
    for w in floor.walls:
        cv2.polylines(img, [px(w.line.coords)], False, (25, 25, 25), 12 if w.exterior else 8)
    cv2.putText(img, "FLUCHTPLAN EG", (40, 80), cv2.FONT_HERSHEY_SIMPLEX, 2.0, (0, 120, 0), 4)
    cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, 90])


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """(result, local->pixel homography, path of the written report, its text)."""
    d = tmp_path_factory.mktemp("report")
    res = scene.session_result(0)
    l2p = _local_to_pixel()
    _plan_photo(d / "plan_0.jpg", res.model.floor(0), l2p)
    res = dataclasses.replace(res, plans=(PlanSheet(0, str(d / "plan_0.jpg"), np.linalg.inv(l2p)),),
                              figures={"distance_m": 61.25, "steps": res.steps.n, "floors": 2,
                                       "matched_rms_m": 0.121, "captures": 2,
                                       "stage_seconds": {"imu": 1.25, "plan": 3.5, "match": 0.8},
                                       "scene": "two_floor_office", "seed": 0})
    out = write_report(d / "out" / "report.html", res, title="two_floor_office", date="2026-12-13 09:00")
    return res, l2p, out, out.read_text(encoding="utf-8")


def _svgs(text: str) -> list[ET.Element]:
    return [ET.fromstring(s) for s in re.findall(r"<svg\b.*?</svg>", text, flags=re.S)]


def _plan_svgs(text: str) -> list[ET.Element]:
    return [s for s in _svgs(text) if "plan" in s.get("class", "")]


def _layer(svg: ET.Element, key: str) -> ET.Element:
    return next(g for g in svg.iter(SVG + "g") if g.get("data-layer") == key)


def _path_points(d: str) -> np.ndarray:
    return np.array([float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", d)]).reshape(-1, 2)


# --------------------------------------------------------------------------- pure Python

def test_self_contained_and_complete(case):
    res, _, out, text = case
    assert out.name == "report.html" and sorted(p.name for p in out.parent.iterdir()) == ["report.html"]
    refs = re.findall(r"""\b(?:src|href)\s*=\s*["']([^"']*)["']""", text, flags=re.I)
    refs += re.findall(r"""url\(\s*["']?([^)"']*)""", text)
    assert refs and all(r.startswith(("data:", "#")) for r in refs), [r[:60] for r in refs if not r.startswith(("data:", "#"))]
    assert not re.search(r"<link\b|<script\b[^>]*\bsrc|@import|<iframe|<object", text, flags=re.I)
    assert set(re.findall(r"https?://[^\s\"'<>]+", text)) == {"http://www.w3.org/2000/svg"}
    for c in res.captures:
        assert text.count(c.name) >= 2, c.name  # table row and camera marker
    for w in res.warnings:
        assert w in text
    assert "Session with warnings (1)" in text and "EPSG:25832" in text and "0.1.0" in text
    assert "513,000.000" in text and "5,402,000.000" in text and "61.25 m" in text and "imu 1.25 s" in text
    svgs = _svgs(text)
    assert len(svgs) == 2 + 1 + len(res.captures)  # two floors, the chart, the thumbnails
    # the embedded photo: cropped to the content (within the 2000 x 1200 original), drawn over
    # the original pixels it came from, downscaled to at most 1600 px wide
    img = next(e for e in svgs[0].iter(SVG + "image"))
    x, y, w, h = (int(img.get(k)) for k in ("x", "y", "width", "height"))
    assert 0 <= x and 0 <= y and x + w <= 2000 and y + h <= 1200 and w * h < 2000 * 1200
    vb = [float(v) for v in svgs[0].get("viewBox").split()]
    assert vb[0] >= x - 1 and vb[1] >= y - 1 and vb[0] + vb[2] <= x + w + 1 and vb[1] + vb[3] <= y + h + 1
    jpg = base64.b64decode(img.get("href").split(",", 1)[1])
    dec = cv2.imdecode(np.frombuffer(jpg, np.uint8), cv2.IMREAD_COLOR)
    assert dec.shape[1] == min(w, 1600) and abs(dec.shape[0] - h * dec.shape[1] / w) <= 1


def test_overlay_in_photo_pixels(case):
    res, l2p, _, text = case
    f0 = res.model.floor(0)
    svg = _plan_svgs(text)[0]
    walls = [_path_points(p.get("d")) for p in _layer(svg, "walls").iter(SVG + "path")]
    assert len(walls) == len(f0.walls)
    for got, w in zip(walls, f0.walls):
        assert np.abs(got - apply(l2p, np.asarray(w.line.coords))).max() < 0.06
    rooms = [p for p in _layer(svg, "rooms").iter(SVG + "path")]
    assert len(rooms) == len(f0.rooms)
    # the camera of room_001 (floor 0) at its projected position; room_104 (floor 1) absent
    cams = [g for g in _layer(svg, "captures").iter(SVG + "g") if g.get("class") == "cam"]
    assert [c.find(SVG + "title").text for c in cams] == ["capture room_001"]
    xy = [float(v) for v in re.findall(r"translate\(([-\d.]+) ([-\d.]+)\)", ET.tostring(cams[0], encoding="unicode"))[0]]
    assert np.hypot(*(np.array(xy) - apply(l2p, res.captures[0].position[:2]))) < 0.1
    # matched track of floor 0 only: back in metres within 3 cm of the track, never in room 1.03
    p2l = np.linalg.inv(l2p)
    lines = [_path_points(p.get("points").replace(",", " ")) for p in _layer(svg, "matched").iter(SVG + "polyline")]
    pts = apply(p2l, np.concatenate(lines))
    trk = res.track.xyz
    floor0 = LineString(trk[trk[:, 2] < 0.5, :2])
    assert max(floor0.distance(Point(p)) for p in pts[::5]) < 0.03
    assert np.hypot(pts[:, 0] - 3.5, pts[:, 1] - 8.0).min() > 2.0
    raw = [p for p in _layer(svg, "raw").iter(SVG + "polyline")]
    assert raw and raw[0].get("stroke-dasharray")
    # symbols with their ISO code as title, "you are here" at its pixel
    titles = [c.find(SVG + "title").text for c in _layer(svg, "symbols").iter(SVG + "circle") if c.find(SVG + "title") is not None]
    assert any(t.startswith("F001") for t in titles) and any(t.startswith("E001") for t in titles)
    yah = next(g for g in _layer(svg, "symbols").iter(SVG + "g") if g.get("class") == "yah")
    c = yah.findall(SVG + "circle")[-1]
    assert np.hypot(float(c.get("cx")) - apply(l2p, np.array([2.0, 5.0]))[0],
                    float(c.get("cy")) - apply(l2p, np.array([2.0, 5.0]))[1]) < 0.1


def test_floor_without_photo_in_metres(case):
    res, _, _, text = case
    svg = _plan_svgs(text)[1]
    assert svg.find(f".//{SVG}image") is None
    assert "No plan photo for this floor" in text
    f1 = res.model.floor(1)
    walls = [_path_points(p.get("d")) for p in _layer(svg, "walls").iter(SVG + "path")]
    south = walls[[i for i, w in enumerate(f1.walls) if w.line.coords[0][1] == 0.0 and w.line.coords[1][1] == 0.0][0]]
    north = walls[[i for i, w in enumerate(f1.walls) if w.line.coords[0][1] == 10.0 and w.line.coords[1][1] == 10.0][0]]
    assert north[:, 1].max() < south[:, 1].min()  # y up: north is drawn above
    width_px = south[:, 0].max() - south[:, 0].min()  # 20 m wide, same scale in y
    assert abs((south[0, 1] - north[0, 1]) / width_px - 10.0 / 20.0) < 1e-3
    cams = [g for g in _layer(svg, "captures").iter(SVG + "g") if g.get("class") == "cam"]
    assert [c.find(SVG + "title").text for c in cams] == ["capture room_104 (flagged)"]


def test_chart_and_captures(case):
    res, _, _, text = case
    chart = next(s for s in _svgs(text) if s.get("class") == "chart")
    st = res.steps
    runs = int(np.sum(np.diff(np.concatenate([[0], st.stair.astype(int), [0]])) == 1))
    stairs = [r for r in chart.iter(SVG + "rect") if r.get("class") == "stair"]
    assert runs >= 1 and len(stairs) == runs
    zline = next(p for p in chart.iter(SVG + "polyline") if p.get("class") == "zline")
    assert len(_path_points(zline.get("points").replace(",", " "))) == st.n
    rows = re.findall(r"<tr class=\"[^\"]*\"><td class=\"name\">(.*?)</tr>", text, flags=re.S)
    assert len(rows) == 2
    cells = [re.sub(r"<svg.*?</svg>|<[^>]+>", "|", r) for r in rows]
    assert "room_001" in cells[0] and "|10|" in cells[0] and "|0.930|" in cells[0] and "|1.8|" in cells[0]
    assert "room_104" in cells[1] and "|9|" in cells[1] and "|1|" in cells[1] and "|7.1|" in cells[1]
    assert "flagged" in cells[1] and "left at the first guess" in cells[1] and "flagged" not in cells[0]
    thumbs = [s for s in _svgs(text) if s.get("class") == "thumb"]
    assert [len([c for c in t.iter(SVG + "circle")]) for t in thumbs] == [1500 + 1, 1500 + 1]  # dots + lens


def test_verdict_and_escaping(tmp_path):
    res = scene.session_result(1)
    ok = dataclasses.replace(res, warnings=(), captures=(dataclasses.replace(res.captures[0]),))
    assert "Session OK" in render_report(ok) and "<p>None.</p>" in render_report(ok)
    assert "Session with failures (1)" in render_report(dataclasses.replace(ok, track=None))
    fails = render_report(dataclasses.replace(ok, figures={"failures": {"cloud": "ICP diverged"}}))
    assert "Session with failures (1)" in fails and "cloud: ICP diverged" in fails
    # the flagged capture is listed even without a warning of its own
    flagged = dataclasses.replace(res, warnings=())
    assert "capture room_104 flagged: fitness 0.41" in render_report(flagged)
    evil = '<script>alert("x")</script>'
    bad = dataclasses.replace(res, warnings=(evil + " & more",),
                              captures=(dataclasses.replace(res.captures[0], name="r<b>1</b>&co", note=evil),),
                              figures={"session": "S<i>", "note_m": 1.5})
    out = write_report(tmp_path / "r.html", bad)
    text = out.read_text(encoding="utf-8")
    assert "<script" not in text and "<b>1" not in text and "S<i>" not in text
    assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; more" in text
    assert "r&lt;b&gt;1&lt;/b&gt;&amp;co" in text and "<h1>S&lt;i&gt;</h1>" in text
    _svgs(text)  # still well-formed
    write_report(out, res)  # replaced atomically, no temporary left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.html"] and "S&lt;i&gt;" not in out.read_text()


# --------------------------------------------------------------------------- headless Chromium

def _chromium() -> str:
    exe = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
    if exe is None:
        msg = "chromium is not installed (apt-get install -y chromium)"
        if os.environ.get("CI") == "true":
            pytest.fail(msg + "; CI must install it")
        pytest.skip(msg)
    return exe


class Cdp:
    """A headless Chromium driven over ``--remote-debugging-pipe``."""

    def __init__(self, exe: str, user_data_dir: Path):
        r_cmd, self.w_cmd = os.pipe()
        self.r_evt, w_evt = os.pipe()

        def to_fd34():  # in the child: our pipe ends become fds 3 (commands) and 4 (events)
            a = fcntl.fcntl(r_cmd, fcntl.F_DUPFD_CLOEXEC, 10)
            b = fcntl.fcntl(w_evt, fcntl.F_DUPFD_CLOEXEC, 10)
            os.dup2(a, 3)
            os.dup2(b, 4)
            os.close(a)
            os.close(b)

        self.proc = subprocess.Popen([exe, *CHROMIUM_FLAGS, f"--user-data-dir={user_data_dir}",
                                      "--remote-debugging-pipe", "about:blank"],
                                     preexec_fn=to_fd34, close_fds=False,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(r_cmd)
        os.close(w_evt)
        self.buf, self.next_id, self.events = b"", 0, []

    def recv(self, timeout: float) -> dict | None:
        end = time.monotonic() + timeout
        while b"\0" not in self.buf:
            left = end - time.monotonic()
            if left <= 0 or not select.select([self.r_evt], [], [], left)[0]:
                return None
            chunk = os.read(self.r_evt, 1 << 16)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe")
            self.buf += chunk
        msg, self.buf = self.buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.w_cmd, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + 30.0
        while time.monotonic() < end:
            m = self.recv(end - time.monotonic())
            if m is None:
                break
            if m.get("id") == self.next_id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)
        raise RuntimeError(f"{method}: no answer from chromium")

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except (RuntimeError, OSError):
            pass
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)
        os.close(self.w_cmd)
        os.close(self.r_evt)


def console_errors(exe: str, url: str, user_data_dir: Path, settle_s: float = 0.5,
                   evaluate: str | None = None) -> tuple[list[str], object]:
    """Load ``url``; (console errors, the value of ``evaluate`` after the load). Errors: uncaught
    exceptions, console.error/assert, and error-level log entries (failed loads, CSP)."""
    cdp = Cdp(exe, user_data_dir)
    try:
        target = cdp.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        sid = cdp.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for m in ("Runtime.enable", "Log.enable", "Page.enable"):
            cdp.call(m, session=sid)
        cdp.call("Page.navigate", {"url": url}, session=sid)
        loaded, end = None, time.monotonic() + 30.0
        while time.monotonic() < end and (loaded is None or time.monotonic() - loaded < settle_s):
            m = cdp.recv(0.1)
            if m is not None:
                cdp.events.append(m)
                if m.get("method") == "Page.loadEventFired" and m.get("sessionId") == sid:
                    loaded = time.monotonic()
        assert loaded is not None, f"{url} did not load within 30 s"
        value = None
        if evaluate:
            value = cdp.call("Runtime.evaluate", {"expression": evaluate, "returnByValue": True},
                             session=sid)["result"].get("value")
    finally:
        cdp.close()
    errors = []
    for m in cdp.events:
        p = m.get("params", {})
        if m.get("method") == "Runtime.exceptionThrown":
            d = p["exceptionDetails"]
            errors.append(f"exception: {d.get('exception', {}).get('description') or d.get('text')}")
        elif m.get("method") == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            errors.append("console." + p["type"] + ": " + " ".join(str(a.get("value", a.get("description")))
                                                                  for a in p.get("args", [])))
        elif m.get("method") == "Log.entryAdded" and p["entry"].get("level") == "error":
            errors.append(f"log ({p['entry'].get('source')}): {p['entry'].get('text')} {p['entry'].get('url', '')}")
    return errors, value


def test_console_check_catches_errors(tmp_path):
    exe = _chromium()
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><html><head><meta charset="utf-8"><title>bad</title></head><body>'
                   '<img src="http://127.0.0.1:47/x.png" alt="">'
                   '<script>console.log("fine"); console.error("boom"); noSuchFunction();</script></body></html>')
    errors, _ = console_errors(exe, bad.as_uri(), tmp_path / "ud1")
    assert any("ReferenceError" in e and "noSuchFunction" in e for e in errors), errors
    assert any(e == "console.error: boom" for e in errors), errors
    assert any("127.0.0.1:47" in e for e in errors), errors
    assert len(errors) == 3 and not any(e.endswith(": fine") for e in errors), errors  # console.log is no error
    good = tmp_path / "good.html"
    good.write_text('<!DOCTYPE html><html><head><meta charset="utf-8"><title>ok</title></head><body>'
                    '<script>console.log("fine");</script></body></html>')
    assert console_errors(exe, good.as_uri(), tmp_path / "ud2")[0] == []


def test_report_in_chromium(case, tmp_path):
    exe = _chromium()
    _, _, out, _ = case
    errors, rect = console_errors(exe, out.as_uri(), tmp_path / "ud1", evaluate=(
        "JSON.stringify([document.querySelector('svg.plan').getBoundingClientRect(), "
        "document.querySelectorAll('svg').length, document.getElementById('verdict').textContent, "
        "(function () { var g = document.querySelector('#floor-f0 [data-layer=matched]'), a = getComputedStyle(g).display;"
        " document.getElementById('f0-matched').click(); return [a, getComputedStyle(g).display]; })()])"))
    assert errors == []
    rect, n_svg, verdict, toggled = json.loads(rect)
    assert n_svg == 5 and verdict == "Session with warnings (1)"
    assert toggled[0] != "none" and toggled[1] == "none"  # the CSS layer toggle hides the track
    shot = tmp_path / "report.png"
    subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'ud2'}", f"--screenshot={shot}",
                    out.as_uri()], check=True, timeout=60, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    img = cv2.imread(str(shot), cv2.IMREAD_COLOR)
    assert img.shape == (2000, 1280, 3)
    assert float(img.std()) > 20.0
    q = (img // 16).astype(np.int32)
    assert len(np.unique(q[..., 0] * 256 + q[..., 1] * 16 + q[..., 2])) > 60  # distinct colours
    x0, y0 = int(rect["left"]), int(rect["top"])
    x1, y1 = int(rect["right"]), min(int(rect["bottom"]), img.shape[0])
    assert x1 - x0 > 1000 and y1 - y0 > 500
    plan = img[y0:y1, x0:x1].astype(int)
    white = (plan > 240).all(axis=2).mean()  # the photo's paper margin is white, the building not
    assert white < 0.6, white
    dark = (plan < 60).all(axis=2).mean()  # walls
    assert dark > 0.01, dark
    r, g, b = (int(MATCHED_COLOR[i:i + 2], 16) for i in (1, 3, 5))
    red = (np.abs(plan[..., 2] - r) < 40) & (np.abs(plan[..., 1] - g) < 40) & (np.abs(plan[..., 0] - b) < 40)
    assert red.sum() > 300, red.sum()  # the matched track is drawn
    keep = os.environ.get("INDOORMAP_REPORT_SCREENSHOT")
    if keep:
        shutil.copyfile(shot, keep)
