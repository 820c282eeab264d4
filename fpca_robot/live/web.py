"""The live control page: a local web page that steers a :class:`LiveSynth`.

:class:`ControlPage` serves (standard library ``http.server``, on the loopback by default):

- ``GET /``: the page: one slider per coefficient over +-3 sqrt(lambda_i), a button per
  training clip, a stop button, and the loop's phase, coefficients, rate and limit margin
  refreshed from ``/state`` four times a second;
- ``GET /state``: JSON (``u_s``, ``phase``, ``alpha``, ``target``, ``rate_hz``,
  ``min_margin_rad``, ``margin_rad`` (the last goal's), ``commands`` applied, ``stopped``);
- ``POST /command``: one command line in the body, the syntax of
  :mod:`fpca_robot.live.commands` without a time (``coef=...``, ``clip=NAME``, ``stop``);
  it is prepared (limit QP) on the server's thread and applied at the next cycle. The
  reply is ``{"ok": true}`` or ``{"ok": false, "error": ...}`` with status 400.

Not served: a view of the robot (no MuJoCo render or 3D view yet).
"""

from __future__ import annotations

import html
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np

from fpca_robot.live.commands import CommandError, parse_command
from fpca_robot.live.synth import LiveSynth

__all__ = ["ControlPage"]

_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>fpca-robot live</title>
<style>body{{font-family:sans-serif;margin:2em}} .row{{margin:.4em 0}}
input[type=range]{{width:30em}} #state{{font-family:monospace;white-space:pre}}</style>
</head><body>
<h1>fpca-robot live</h1>
{sliders}
<div class="row">{clips}</div>
<div class="row"><button id="stop" onclick="send('stop')">stop</button></div>
<div id="state">waiting for the loop...</div>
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
for (let i = 0; i < n; i++) {{
  const s = document.getElementById('a' + i);
  s.addEventListener('input', () => {{ document.getElementById('v' + i).textContent = s.value; }});
  s.addEventListener('change', coefs);
}}
function poll() {{
  fetch('/state').then(r => r.json()).then(s => {{
    document.getElementById('state').textContent =
      'walk time ' + s.u_s.toFixed(2) + ' s, phase ' + s.phase.toFixed(3) +
      '\\ncoefficients ' + s.alpha.map(x => x.toFixed(3)).join(', ') +
      '\\nrate ' + s.rate_hz.toFixed(1) + ' Hz, limit margin ' + s.margin_rad.toFixed(3) +
      ' rad (least ' + s.min_margin_rad.toFixed(3) + ')' + (s.stopped ? '\\nstopped' : '');
  }}).catch(() => {{}});
}}
setInterval(poll, 250);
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
    """

    def __init__(self, synth: LiveSynth, host: str = "127.0.0.1", port: int = 0) -> None:
        self.synth = synth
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
                else:
                    self._reply(404, b"not found", "text/plain")

            def do_POST(self) -> None:  # noqa: N802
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
        """Stop serving."""
        self.server.shutdown()
        self.server.server_close()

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
        return _PAGE.format(sliders="\n".join(sliders), clips=clips, n=m.n_components)

    def state(self) -> dict[str, Any]:
        """The loop's state for the page (JSON-ready)."""
        s = self.synth
        u = s.last_u
        starts = s.cycle_starts[-126:]
        rate = (len(starts) - 1) / (starts[-1] - starts[0]) \
            if len(starts) > 1 and starts[-1] > starts[0] else 0.0
        return {"u_s": u, "phase": s.phase(u), "alpha": s.blend.alpha(u).tolist(),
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
                cmd = type(cmd)(None, cmd.kind, cmd.coef, cmd.clip, cmd.text)
            self.synth.schedule(self.synth.prepare(cmd, "web"))
        except CommandError as exc:
            self.synth.refuse(None, text.strip(), str(exc), "web")
            return False, str(exc)
        return True, ""
