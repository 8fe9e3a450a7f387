"""A campaign's files: the journal that makes it resumable, the dataset, JUnit XML.

``<dir>/journal.jsonl``
    One JSON object per finished run, appended and flushed as each run comes
    back (floats round-trip exactly; NaN and inf as JSON's ``NaN``/``Infinity``).
    A restart reads it and skips every run whose ``run_id`` it holds (except
    runs the infrastructure lost). A truncated last line is ignored.
``<dir>/results.parquet``
    The dataset: one row per run of the campaign, in run order. Columns:
    ``index``, ``name``, ``run_id``, ``input.<key>`` per varied key (a number,
    or JSON text for arrays and strings), ``status``, ``verdict`` (pass, fail,
    error), ``message`` (why it did not pass: each violated criterion with its
    metric, value and bound), ``reason``, ``error`` (traceback), every metric
    (``max_error``, ``max_error[1]`` …, see ``metrics.py``), ``duration`` (s, the
    run on its worker), ``worker``, ``host``, ``pid``, ``started`` (UTC),
    ``reused`` (backend reset rather than opened), ``timeseries`` (file or null).
    The schema metadata ``armcosim`` holds the campaign description.
``<dir>/timeseries/<run_id>.parquet``
    The recorded servo samples of a run (``output.timeseries``), columns as ``run.parquet``.
``<dir>/junit.xml``
    One ``testcase`` per run; a failed run is a ``failure`` whose message names
    the metric, its value and the bound; a run that could not be carried out is
    an ``error``.
``<dir>/campaign.json``
    The campaign (``Campaign.describe()``: design with its centred discrepancy,
    parameters, criteria, analysis, base), every run's inputs and ``execution``:
    the workers configured, the workers lost and their addresses, the runs retried,
    the timeouts (strict JSON, written by ``gateway.jsonio``, the one JSON writer).
``<dir>/sensitivity.json``
    With ``[analysis]``: the indices of every metric (``sensitivity.py``).
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import IO, Any

from .. import jsonio
from ..errors import GatewayError
from .metrics import verdict
from .spec import Campaign

STATUSES = ("completed", "stopped", "failed", "timeout", "error", "lost")


class Journal:
    """The append-only record of finished runs (``journal.jsonl``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh: IO[str] | None = None
        self._synced = time.monotonic()

    def load(self) -> dict[str, dict[str, Any]]:
        """Every readable entry by ``run_id`` (a later entry of a run replaces an earlier)."""
        out: dict[str, dict[str, Any]] = {}
        try:
            lines = self.path.read_text(encoding="utf-8").splitlines()
        except FileNotFoundError:
            return out
        except OSError as err:
            raise GatewayError(f"{self.path}: cannot read the journal ({err.strerror})") from err
        for line in lines:
            try:
                entry = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by an interruption
            if isinstance(entry, dict) and isinstance(entry.get("run_id"), str):
                metrics = entry.get("metrics")
                if isinstance(metrics, dict):  # the JSON writer writes NaN as null
                    entry["metrics"] = {k: math.nan if v is None else v
                                        for k, v in metrics.items()}
                out[entry["run_id"]] = entry
        return out

    def append(self, *entries: dict[str, Any]) -> None:
        """Write entries (one line each) and flush them (fsync at most once a second)."""
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.path.open("a", encoding="utf-8")
        self._fh.write("".join(jsonio.dumps(_journal_entry(e), compact=True) + "\n"
                               for e in entries))
        self._fh.flush()
        now = time.monotonic()
        if now - self._synced > 1.0:
            os.fsync(self._fh.fileno())
            self._synced = now

    def close(self) -> None:
        """Flush to disk and close."""
        if self._fh is not None:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            self._fh = None


def _journal_entry(entry: dict[str, Any]) -> dict[str, Any]:
    """``entry`` with its non-finite metrics as None, as the JSON writer writes them.

    Done here, on the one flat dict of floats, so that ``jsonio.dumps`` takes its
    C-encoder path (a settling time of inf sent it through its general conversion:
    0.34 ms a record, the client's largest cost per result).
    """
    metrics = entry.get("metrics")
    if not isinstance(metrics, dict):
        return entry
    return entry | {"metrics": {k: v if not isinstance(v, float) or math.isfinite(v) else None
                                for k, v in metrics.items()}}


def _input_value(v: Any) -> Any:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else \
        json.dumps(v)


def build_rows(campaign: Campaign, entries: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per run of ``campaign`` that has an entry, in run order, with its verdict."""
    rows: list[dict[str, Any]] = []
    for spec in campaign.runs:
        e = entries.get(spec.run_id)
        if e is None:
            continue
        metrics = e["metrics"]
        v, messages = verdict(e["status"], e["reason"], metrics, campaign.criteria)
        row: dict[str, Any] = {"index": spec.index, "name": spec.name, "run_id": spec.run_id}
        for p in campaign.parameters:
            row[f"input.{p.key}"] = _input_value(spec.inputs[p.key])
        row |= {"status": e["status"], "verdict": v, "message": "; ".join(messages),
                "reason": e["reason"], "error": e.get("error", "")}
        row |= {k: float(x) for k, x in metrics.items()}
        row |= {"duration": float(e["duration"]), "worker": e["worker"], "host": e["host"],
                "pid": int(e["pid"]), "started": e["started"], "reused": bool(e["reused"]),
                "timeseries": e.get("timeseries_file") or None}
        rows.append(row)
    return rows


def write_dataset(path: Path, campaign: Campaign, rows: list[dict[str, Any]]) -> Path:
    """Write the rows as one Parquet file (atomically: a temporary file, then rename)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not rows:
        raise GatewayError("no finished run to write")
    columns: dict[str, list[Any]] = {k: [r.get(k) for r in rows] for k in rows[0]}
    fields = []
    for name, values in columns.items():
        if name in ("index", "pid"):
            typ = pa.int64()
        elif name == "reused":
            typ = pa.bool_()
        elif name == "steps":
            typ = pa.int64()
            columns[name] = [None if v is None or math.isnan(v) else int(v) for v in values]
        elif all(isinstance(v, float) for v in values if v is not None) and \
                any(v is not None for v in values):
            typ = pa.float64()
        else:
            typ = pa.string()
        fields.append(pa.field(name, typ))
    schema = pa.schema(fields, metadata={"armcosim": json.dumps(campaign.describe(),
                                                                default=str)})
    table = pa.table(columns, schema=schema)
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)
    return path


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    text = v if isinstance(v, str) else json.dumps(v)
    return text if len(text) <= 40 else text[:37] + "..."


def case_name(row: dict[str, Any], campaign: Campaign) -> str:
    """A test case's name: the run and its inputs, ``payload-0007 [plant.m[6]=2.5]``."""
    parts = [f"{p.key}={_fmt(row[f'input.{p.key}'])}" for p in campaign.parameters]
    name = str(row["name"])
    return name + (f" [{', '.join(parts)}]" if parts else "")


def write_junit(path: Path, campaign: Campaign, rows: list[dict[str, Any]], *,
                wall_time: float) -> Path:
    """JUnit XML (the common Jenkins / GitLab / GitHub structure): one test case per run."""
    failures = sum(r["verdict"] == "fail" for r in rows)
    errors = sum(r["verdict"] == "error" for r in rows)
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime())
    counts = {"tests": str(len(rows)), "failures": str(failures), "errors": str(errors),
              "skipped": "0", "time": f"{wall_time:.3f}"}
    root = ET.Element("testsuites", {"name": f"armcosim sweep {campaign.name}", **counts})
    suite = ET.SubElement(root, "testsuite", {
        "name": campaign.name, **counts, "timestamp": stamp, "hostname": socket.gethostname(),
        "id": "0", "package": f"armcosim.sweep.{campaign.name}"})
    props = ET.SubElement(suite, "properties")
    for name, value in (("method", campaign.method), ("seed", str(campaign.seed)),
                        ("runs", str(len(campaign.runs))), ("source", campaign.source),
                        ("controller_model", campaign.controller_model),
                        *(("criterion", str(c)) for c in campaign.criteria),
                        *(("parameter", p.key) for p in campaign.parameters)):
        ET.SubElement(props, "property", {"name": name, "value": value})
    metric_names = [c.metric for c in campaign.criteria] or ["max_error", "rms_error",
                                                             "max_torque", "settling_time"]
    for r in rows:
        case = ET.SubElement(suite, "testcase", {
            "name": case_name(r, campaign), "classname": f"armcosim.sweep.{campaign.name}",
            "time": f"{r['duration']:.6f}"})
        details = "\n".join(
            [f"run_id = {r['run_id']}", f"status = {r['status']}"]
            + [f"{p.key} = {_fmt(r[f'input.{p.key}'])}" for p in campaign.parameters]
            + [f"{m} = {r[m]:.6g}" for m in dict.fromkeys(metric_names)]
            + [f"worker = {r['worker']} (host {r['host']}, pid {r['pid']})"])
        if r["verdict"] == "error":
            kind = r["reason"].split(":", 1)[0] if r["reason"] else r["status"]
            el = ET.SubElement(case, "error", {"message": r["message"], "type": kind})
            el.text = r["error"] or r["reason"]
        elif r["verdict"] == "fail":
            kind = "criterion" if r["status"] == "completed" else r["status"]
            el = ET.SubElement(case, "failure", {"message": r["message"], "type": kind})
            el.text = r["message"].replace("; ", "\n") + "\n\n" + details
        out = ET.SubElement(case, "system-out")
        out.text = details
    ET.indent(root)
    tmp = path.with_suffix(".xml.tmp")
    ET.ElementTree(root).write(tmp, encoding="UTF-8", xml_declaration=True)
    tmp.replace(path)
    return path
