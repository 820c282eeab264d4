"""The live control page: a local web page that steers a :class:`LiveSynth`.

:class:`ControlPage` serves (standard library ``http.server``, on the loopback by default):

- ``GET /``: the page: a start and a stop button, one slider per coefficient over
  +-3 sqrt(lambda_i), a cadence slider (``cadence=F``), a button per training clip, the
  view of the robot, and the loop's phase, coefficients, cadence, rate and limit margin
  refreshed from ``/state`` four times a second;
- ``GET /state``: JSON (``started``, ``running`` (the loop has made a goal), ``u_s``,
  ``phase``, ``cadence``, ``alpha``, ``target``, ``rate_hz``, ``min_margin_rad``,
  ``margin_rad`` (the last goal's), ``commands`` applied, ``stopped``, ``view_frames``,
  ``view_error``);
- ``GET /view.jpg``: the latest picture of the robot (:class:`~fpca_robot.live.view.RobotView`:
  the twin's MuJoCo render, or the commanded pose drawn kinematically); 503 before the
  first frame or without a view, with the reason;
- ``POST /start``: start the walk (sets :attr:`ControlPage.started`, which the session
  waits for; ``{"ok": true}``; again while it runs: nothing more);
- ``POST /command``: one command line in the body, the syntax of
  :mod:`fpca_robot.live.commands` without a time (``coef=...``, ``clip=NAME``, ``stop``);
  it is prepared (limit QP) on the server's thread and applied at the next cycle. The
  reply is ``{"ok": true}`` or ``{"ok": false, "error": ...}`` with status 400. ``stop``
  ramps the robot to a hold and ends the session.
"""

from __future__ import annotations

import dataclasses
import html
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np

from fpca_robot.live.commands import CADENCE_MAX, CADENCE_MIN, CommandError, parse_command
from fpca_robot.live.synth import LiveSynth
from fpca_robot.live.view import RobotView

__all__ = ["ControlPage"]

_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>fpca-robot live</title>
<style>body{{font-family:sans-serif;margin:2em}} .row{{margin:.4em 0}}
input[type=range]{{width:30em}} #state{{font-family:monospace;white-space:pre}}</style>
</head><body>
<h1>fpca-robot live</h1>
<div class="row"><button id="start" onclick="start()">start</button>
<button id="stop" onclick="send('stop')">stop</button></div>
<div style="display:flex;gap:2em"><div>
{sliders}
<div class="row">cadence <input type="range" id="cadence" min="{cmin}" max="{cmax}"
 step="0.05" value="1" style="width:15em"> <span id="vc">1</span></div>
<div class="row">{clips}</div>
<div id="state">waiting for start...</div></div>
<div><img id="view" alt="the robot" width="320" height="240"><div id="viewinfo"></div></div>
</div>
<script>
const n = {n};
function send(line) {{
  return fetch('/command', {{method: 'POST', body: line}}).then(r => r.json()).then(j => {{
    document.getElementById('reply').textContent = j.ok ? 'applied: ' + line : j.error; }});
}}
function coefs() {{
  const a = [];
  for (let i = 0; i < n; i++) a.push(document.getElementById('a' + i).value);
  send('coef=' + a.join(','));
}}
const cad = document.getElementById('cadence');
cad.addEventListener('input', () => {{ document.getElementById('vc').textContent = cad.value; }});
cad.addEventListener('change', () => send('cadence=' + cad.value));
for (let i = 0; i < n; i++) {{
  const s = document.getElementById('a' + i);
  s.addEventListener('input', () => {{ document.getElementById('v' + i).textContent = s.value; }});
  s.addEventListener('change', coefs);
}}
function start() {{
  return fetch('/start', {{method: 'POST'}}).then(r => r.json()).then(j => {{
    document.getElementById('reply').textContent = 'started'; }});
}}
let viewBusy = false;
function refreshView() {{
  if (viewBusy) return;
  viewBusy = true;
  const img = new Image();
  img.onload = () => {{ document.getElementById('view').src = img.src; viewBusy = false; }};
  img.onerror = () => {{ viewBusy = false; }};
  img.src = '/view.jpg?t=' + Date.now();
}}
function poll() {{
  fetch('/state').then(r => r.json()).then(s => {{
    document.getElementById('start').disabled = s.started;
    document.getElementById('viewinfo').textContent = s.view_error ||
      (s.view_frames + ' frames');
    if (!s.running) {{
      document.getElementById('state').textContent = s.started ? 'starting...' :
        'waiting for start';
      return;
    }}
    document.getElementById('state').textContent =
      'walk time ' + s.u_s.toFixed(2) + ' s, phase ' + s.phase.toFixed(3) +
      '\\ncoefficients ' + s.alpha.map(x => x.toFixed(3)).join(', ') +
      '\\ncadence ' + s.cadence.toFixed(2) +
      '\\nrate ' + s.rate_hz.toFixed(1) + ' Hz, limit margin ' + s.margin_rad.toFixed(3) +
      ' rad (least ' + s.min_margin_rad.toFixed(3) + ')' + (s.stopped ? '\\nstopped' : '');
  }}).catch(() => {{}});
}}
setInterval(poll, 250);
setInterval(refreshView, 250);
</script>
<div id="reply"></div>
</body></html>
"""


class ControlPage:
    """The control page of one live session (module docstring).

    Args:
        synth: the live goal source.
        host: address to bind (default the loopback).
        port: TCP port (0: any free one; see :attr:`url`).
        view: the picture of the robot for ``/view.jpg``; ``None``: none.

    Attributes:
        started: set by ``POST /start`` (or :meth:`start_walk`); the session waits on it.
    """

    def __init__(self, synth: LiveSynth, host: str = "127.0.0.1", port: int = 0, *,
                 view: RobotView | None = None) -> None:
        self.synth, self.view = synth, view
        self.started = threading.Event()
        page = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:
                return

            def _reply(self, code: int, body: bytes, kind: str) -> None:
                self.send_response(code)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:  # noqa: N802 - the http.server name
                if self.path == "/":
                    self._reply(200, page.html().encode(), "text/html; charset=utf-8")
                elif self.path == "/state":
                    self._reply(200, json.dumps(page.state()).encode(), "application/json")
                elif self.path.split("?", 1)[0] == "/view.jpg":
                    jpeg = page.view.jpeg() if page.view is not None else None
                    if jpeg is None:
                        why = "no view of the robot" if page.view is None else \
                            page.view.error or "no frame yet"
                        self._reply(503, why.encode(), "text/plain")
                    else:
                        self._reply(200, jpeg, "image/jpeg")
                else:
                    self._reply(404, b"not found", "text/plain")

            def do_POST(self) -> None:  # noqa: N802
                if self.path == "/start":
                    page.start_walk()
                    self._reply(200, b'{"ok": true}', "application/json")
                    return
                if self.path != "/command":
                    self._reply(404, b"not found", "text/plain")
                    return
                size = int(self.headers.get("Content-Length") or 0)
                text = self.rfile.read(min(size, 4096)).decode("utf-8", "replace")
                ok, error = page.command(text)
                self._reply(200 if ok else 400,
                            json.dumps({"ok": ok, "error": error}).encode(),
                            "application/json")

        self.server = ThreadingHTTPServer((host, port), Handler)
        self.server.daemon_threads = True
        self._thread = threading.Thread(target=self.server.serve_forever, name="live-web",
                                        daemon=True)

    @property
    def url(self) -> str:
        """The page's address."""
        host, port = self.server.server_address[:2]
        name = host.decode() if isinstance(host, bytes) else str(host)
        return f"http://{name}:{port}/"

    def start(self) -> ControlPage:
        """Serve on a background thread."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving (and the view)."""
        self.server.shutdown()
        self.server.server_close()
        if self.view is not None:
            self.view.close()

    def start_walk(self) -> None:
        """What the start button does: let the waiting session begin."""
        self.started.set()

    def wait_start(self, poll_s: float = 0.2) -> None:
        """Block until start (Ctrl-C still interrupts: the wait wakes every ``poll_s``)."""
        while not self.started.wait(poll_s):
            pass

    def html(self) -> str:
        """The page, with a slider per coefficient and a button per clip."""
        m = self.synth.model
        sliders = []
        for i, sd in enumerate(m.stddevs):
            a = float(self.synth.blend.target[i])
            step = 3 * sd / 100
            sliders.append(f'<div class="row">a{i + 1} <input type="range" id="a{i}" '
                           f'min="{-3 * sd:.6g}" max="{3 * sd:.6g}" step="{step:.3g}" '
                           f'value="{a:.6g}"> <span id="v{i}">{a:.4g}</span></div>')
        clips = " ".join(f'<button class="clip" onclick="send(\'clip={html.escape(c)}\')">'
                         f"{html.escape(c)}</button>" for c in m.clip_names)
        return _PAGE.format(sliders="\n".join(sliders), clips=clips, n=m.n_components,
                            cmin=CADENCE_MIN, cmax=CADENCE_MAX)

    def state(self) -> dict[str, Any]:
        """The loop's state for the page (JSON-ready)."""
        s = self.synth
        u = s.last_u
        starts = s.cycle_starts[-126:]
        rate = (len(starts) - 1) / (starts[-1] - starts[0]) \
            if len(starts) > 1 and starts[-1] > starts[0] else 0.0
        view = self.view
        return {"started": self.started.is_set(), "running": s.last_goal is not None,
                "view_frames": view.frames if view is not None else 0,
                "view_error": (view.error if view is not None else "no view of the robot"),
                "u_s": u, "phase": s.last_phase, "cadence": float(s.pace.alpha(u)[0]),
                "alpha": s.blend.alpha(u).tolist(),
                "target": s.blend.target.tolist(), "rate_hz": rate,
                "margin_rad": s.last_margin_rad,
                "min_margin_rad": float(s.min_margin_rad)
                if np.isfinite(s.min_margin_rad) else 0.0,
                "commands": sum(1 for r in s.records if not r["refused"]),
                "stopped": s.stopped}

    def command(self, text: str) -> tuple[bool, str]:
        """Prepare and queue one command line from the page."""
        try:
            cmd = parse_command(text, "web", time_optional=True)
            if cmd is None:
                raise CommandError("web: an empty command")
            if cmd.t_s is not None:
                cmd = dataclasses.replace(cmd, t_s=None)
            self.synth.schedule(self.synth.prepare(cmd, "web"))
        except CommandError as exc:
            self.synth.refuse(None, text.strip(), str(exc), "web")
            return False, str(exc)
        return True, ""
