"""``camarray view DIR``: live synthetic aperture refocusing in a web page (SIG05 §6: the paper refocused live).

A local server (the standard library's ``http.server``, bound to 127.0.0.1) serves one page with a depth
slider (even in 1/Z between ``near`` and ``far``) and a frame slider; each move asks the server for the
picture at that depth and frame, which it computes on request with the compiled kernel
(:class:`pipeline.kernels.RefocusKernel`: one kernel per frame, its views uploaded once, kept for the last
few frames). ``GET /refocus.png?depth=Z&frame=N`` is the picture itself (8-bit PNG), ``GET /info`` the
slider ranges. ``--screenshot FILE`` starts the server, photographs the page with headless Chromium, and
stops.

The page's URL may carry ``depth``, ``frame`` and ``move``: the sliders start at ``depth``/``frame``, and after
the first picture has loaded the depth slider is moved to ``move`` the way a hand would (an ``input`` event) —
how ``tests/test_view.py`` drives it. After every picture the page records what it shows on its ``<body>``
(``data-state="loaded"``, ``data-src``).
"""

from __future__ import annotations

import http.server
import json
import os
import sys
import threading
from collections import OrderedDict
from urllib.parse import parse_qs, urlparse

import numpy as np

from camarray.apps.common import load_views
from camarray.apps.pictures import u8
from camarray.report.browser import chromium
from common.errors import SensorError
from pipeline.aperture.refocus import FocalPlane, refocus_homographies

__all__ = ["RefocusService", "serve", "screenshot", "PAGE"]

KEEP_FRAMES = 4  #: kernels (uploaded views) kept for this many frames

PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>camarray view</title>
<style>body{font:14px sans-serif;margin:16px;background:#202124;color:#e8eaed}img{display:block;margin-top:10px;
image-rendering:pixelated;width:640px;border:1px solid #555}
.controls{display:grid;grid-template-columns:auto auto 260px auto auto;gap:6px 10px;align-items:center;
width:max-content;white-space:nowrap}.controls input{width:260px;margin:0}.end{color:#9aa0a6;font-size:12px}
.val{min-width:9ch;font-variant-numeric:tabular-nums}</style>
</head><body data-state="loading">
<h3>camarray view: synthetic aperture of __NAME__ (__CAMERAS__ cameras)</h3>
<div class="controls">
<label for="depth">focus depth</label><span class="end">__NEAR_TEXT__ m</span>
<input id="depth" type="range" min="0" max="1000" step="1" aria-label="focus depth, m">
<span class="end">__FAR_TEXT__ m</span><span class="val"><span id="dval"></span> m</span>
<label for="frame">frame</label><span class="end">0</span>
<input id="frame" type="range" min="0" max="__LAST__" step="1" aria-label="frame">
<span class="end">__LAST__</span><span class="val">frame <span id="fval"></span></span>
</div>
<img id="img" alt="refocused view">
<script>
const near = __NEAR__, far = __FAR__;
const depthOf = v => 1 / (1 / near + (1 / far - 1 / near) * v / 1000);
const sliderOf = z => Math.round(1000 * (1 / z - 1 / near) / (1 / far - 1 / near));
const q = new URLSearchParams(location.search);
const depth = document.getElementById("depth"), frame = document.getElementById("frame");
const img = document.getElementById("img");
let move = q.has("move") ? parseFloat(q.get("move")) : null;
depth.value = sliderOf(q.has("depth") ? parseFloat(q.get("depth")) : __START__);
frame.value = q.has("frame") ? parseInt(q.get("frame")) : 0;
function update() {
  const z = depthOf(+depth.value);
  document.getElementById("dval").textContent = z.toFixed(3);
  document.getElementById("fval").textContent = frame.value;
  document.body.dataset.state = "loading";
  img.src = "/refocus.png?depth=" + z.toFixed(4) + "&frame=" + frame.value;
}
img.onload = () => {
  document.body.dataset.state = "loaded";
  document.body.dataset.src = img.getAttribute("src");
  if (move !== null) { depth.value = sliderOf(move); move = null; depth.dispatchEvent(new Event("input")); }
};
depth.addEventListener("input", update);
frame.addEventListener("input", update);
update();
</script></body></html>
"""


class RefocusService:
    """Refocused pictures of one directory's capture, on request."""

    def __init__(self, directory: str, capture: str | None = None, near_m: float | None = None,
                 far_m: float | None = None):
        views, self.cal, host = load_views(directory, 0, capture)
        self.directory, self.capture = directory, capture
        self.frames = host.frames_per_camera
        self.size = next(iter(views.values())).shape[1::-1]
        z0 = float(self.cal.object_distance_m)
        self.near_m, self.far_m = near_m or 0.5 * z0, far_m or 2.0 * z0
        if not 0 < self.near_m < self.far_m:
            raise SensorError(f"--near {self.near_m:g} and --far {self.far_m:g} m: give 0 < NEAR < FAR")
        self.start_m = z0
        self.cameras = len(views)
        self._kernels: OrderedDict[int, object] = OrderedDict()
        self._kernels[0] = self._kernel(views)

    @staticmethod
    def _kernel(views):
        from pipeline.kernels import RefocusKernel  # noqa: PLC0415 — Dr.Jit: DRJIT_LIBLLVM_PATH set by the caller

        return RefocusKernel(views)

    def picture(self, depth_m: float, frame: int) -> np.ndarray:
        """The 8-bit RGB picture at ``depth_m`` of frame ``frame``."""
        if not 0 <= frame < self.frames:
            raise SensorError(f"frame {frame} is not one of 0..{self.frames - 1}")
        if frame not in self._kernels:
            self._kernels[frame] = self._kernel(load_views(self.directory, frame, self.capture)[0])
            while len(self._kernels) > KEEP_FRAMES:
                self._kernels.popitem(last=False)
        self._kernels.move_to_end(frame)
        image, _ = self._kernels[frame].frame(refocus_homographies(self.cal, FocalPlane(depth_m), self.size))
        return u8(image)

    def page(self) -> str:
        values = {"__NAME__": os.path.basename(os.path.abspath(self.directory)), "__CAMERAS__": str(self.cameras),
                  "__LAST__": str(self.frames - 1), "__NEAR__": repr(self.near_m), "__FAR__": repr(self.far_m),
                  "__START__": repr(self.start_m), "__NEAR_TEXT__": f"{self.near_m:.2f}",
                  "__FAR_TEXT__": f"{self.far_m:.2f}"}
        out = PAGE
        for k, v in values.items():
            out = out.replace(k, v)
        return out


def _handler(service: RefocusService, lock: threading.Lock):
    import cv2  # noqa: PLC0415

    class Handler(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):  # quiet: one line per picture would drown the terminal
            pass

        def _send(self, code: int, body: bytes, kind: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self):  # noqa: N802 — http.server's name
            url = urlparse(self.path)
            if url.path == "/":
                return self._send(200, service.page().encode(), "text/html; charset=utf-8")
            if url.path == "/info":
                info = {"frames": service.frames, "near_m": service.near_m, "far_m": service.far_m,
                        "cameras": service.cameras}
                return self._send(200, json.dumps(info).encode(), "application/json")
            if url.path == "/refocus.png":
                q = parse_qs(url.query)
                try:
                    depth, frame = float(q["depth"][0]), int(q.get("frame", ["0"])[0])
                    with lock:  # one kernel call at a time
                        rgb = service.picture(depth, frame)
                except (KeyError, ValueError, SensorError) as exc:
                    return self._send(400, f"bad request: {exc}".encode(), "text/plain; charset=utf-8")
                ok, png = cv2.imencode(".png", rgb[..., ::-1])
                return self._send(200, png.tobytes(), "image/png")
            return self._send(404, b"not found", "text/plain")

    return Handler


def start(service: RefocusService, port: int = 0) -> http.server.HTTPServer:
    """A server for ``service`` on 127.0.0.1 (``port`` 0: a free one), running in a daemon thread."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", port), _handler(service, threading.Lock()))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def serve(service: RefocusService, port: int) -> None:
    server = start(service, port)
    print(f"camarray view: http://127.0.0.1:{server.server_address[1]}/ (Ctrl-C to stop)", file=sys.stderr)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        server.shutdown()
        server.server_close()


def screenshot(service: RefocusService, path: str, query: str = "") -> str:
    """The page, photographed by headless Chromium into ``path`` (PNG); returns the page's URL."""
    server = start(service)
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/{query}"
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        p = chromium([f"--screenshot={os.path.abspath(path)}", "--window-size=700,640", url])
        if not os.path.exists(path):
            raise SensorError(f"chromium wrote no screenshot: {p.stderr.strip().splitlines()[-1:]}")
        return url
    finally:
        server.shutdown()
        server.server_close()
