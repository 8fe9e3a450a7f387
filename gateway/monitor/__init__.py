"""The live monitor: a local web page that watches and steers the runs it starts.

The paper's third part (a 3-D and 2-D graphical monitoring system and the
interface window of the PID controller), as a browser page served from this
machine: ``armcosim monitor --config RUN.toml`` or ``--demo``.

* :mod:`.tap` — the control loop's observer: a lock-free ring of published step numbers
  (the rows stay in the run's recording) and a command queue;
* :mod:`.session` — runs (settings between runs, one run at a time, recorded);
* :mod:`.bridge` — what changed since the last frame, collected in the loop's process;
* :mod:`.server` — starts the web-server process and runs the bridge thread;
* :mod:`.worker` — the web-server process: HTTP for the page, one WebSocket, 127.0.0.1;
* :mod:`.hub` — (in the worker) the history, poses, tool paths and per-tab deltas;
* :mod:`.protocol` — what a tab may send, checked in the worker;
* ``static/`` — the page (HTML, CSS and JavaScript written for it; no CDN).

Drive panel: a backend that has ``backend_status() -> dict`` (JSON-safe) gets a
"Drives" card, read ten times a second from the loop's thread (shown at the frame rate), e.g.::

    {"bus_load": 0.31,                      # scalars: one tile each ("…load": a bar)
     "drives": [{"node": 1, "state": "OPERATION ENABLED", "mode": "cst",
                 "last_emcy": "0x7305 encoder"}, …]}   # one row per drive, any keys

A ``fault_reset()`` method receives the page's *Reset faults* (during a run, from
the loop's thread; between runs, when the next run opens the backend).
"""

from __future__ import annotations

from .protocol import ProtocolError, Request, parse_request
from .session import MonitorError, Run, RunManager, RunSettings
from .tap import LoopTap, SampleBlock, publish_every

__all__ = ["LoopTap", "MonitorError", "ProtocolError", "Request", "Run", "RunManager",
           "RunSettings", "SampleBlock", "parse_request", "publish_every"]
