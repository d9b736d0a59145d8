#!/usr/bin/env python3
"""A small typed client of kincal's REST API, using only Python's standard library.

Uploads a calibration CSV, submits a Stage 2 job, polls it to the end, and downloads the
calibrated robot as URDF:

    python3 examples/client.py --url http://127.0.0.1:8080 --data cal.csv --robot HP20D \\
        --model dh- --urdf calibrated.urdf [--token TOKEN]

The token may also come from KINCAL_TOKEN. Exit code 0 when the job succeeded and the URDF was
written; 1 with the server's error message otherwise. `tests/client_example.rs` runs it against a
live server.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from typing import Any, Optional


class ApiError(Exception):
    """A non-2xx answer: its status and the server's {"error": ...} message."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(f"{status}: {message}")
        self.status = status
        self.message = message


@dataclass(frozen=True)
class Dataset:
    id: str  # a UUID
    name: str
    kind: str
    points: int
    joints: int
    owner: Optional[str]

    @staticmethod
    def from_json(v: dict[str, Any]) -> "Dataset":
        return Dataset(str(v["id"]), str(v["name"]), str(v["kind"]), int(v["points"]),
                       int(v["joints"]), v.get("owner"))


@dataclass(frozen=True)
class Job:
    id: str  # a UUID
    status: str
    progress: float
    error: Optional[str]
    result: Optional[dict[str, Any]]

    FINAL = ("succeeded", "failed", "cancelled")

    @property
    def finished(self) -> bool:
        return self.status in Job.FINAL

    @staticmethod
    def from_json(v: dict[str, Any]) -> "Job":
        return Job(str(v["id"]), str(v["status"]), float(v.get("progress") or 0.0),
                   v.get("error"), v.get("result"))


class Client:
    def __init__(self, url: str, token: Optional[str] = None, timeout: float = 60.0) -> None:
        self.url = url.rstrip("/")
        self.token = token
        self.timeout = timeout

    def _send(self, method: str, path: str, body: Optional[bytes] = None,
              content_type: Optional[str] = None) -> tuple[bytes, dict[str, str]]:
        req = urllib.request.Request(self.url + path, data=body, method=method)
        req.add_header("Accept", "application/json")
        if content_type:
            req.add_header("Content-Type", content_type)
        if self.token:
            req.add_header("Authorization", f"Bearer {self.token}")
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as resp:
                return resp.read(), {k.lower(): v for k, v in resp.headers.items()}
        except urllib.error.HTTPError as e:
            raw = e.read()
            try:
                message = json.loads(raw)["error"]
            except (ValueError, KeyError, TypeError):
                message = raw.decode("utf-8", "replace") or e.reason
            raise ApiError(e.code, str(message)) from None

    def _json(self, method: str, path: str, body: Any = None) -> Any:
        data = None if body is None else json.dumps(body).encode()
        raw, _ = self._send(method, path, data, "application/json" if data else None)
        return json.loads(raw)

    def upload_csv(self, csv: bytes, name: str) -> Dataset:
        query = urllib.parse.urlencode({"name": name})
        raw, _ = self._send("POST", f"/api/datasets?{query}", csv, "text/csv")
        return Dataset.from_json(json.loads(raw))

    def submit(self, dataset: Dataset, robot: str, model: str, calibrate_tool: bool) -> Job:
        body = {"dataset_id": dataset.id, "robot": robot, "model": model,
                "calibrate_tool": calibrate_tool}
        v = self._json("POST", "/api/jobs", body)
        return Job(str(v["id"]), str(v["status"]), 0.0, None, None)

    def job(self, job_id: str, wait_s: float = 0.0) -> Job:
        query = f"?wait={wait_s:g}" if wait_s > 0 else ""
        return Job.from_json(self._json("GET", f"/api/jobs/{job_id}{query}"))

    def wait(self, job_id: str, give_up_s: float = 600.0) -> Job:
        """The job once it ends: the server holds each request until then, up to 20 s."""
        deadline = time.monotonic() + give_up_s
        while True:
            j = self.job(job_id, wait_s=20.0)
            if j.finished:
                return j
            if time.monotonic() > deadline:
                raise TimeoutError(f"job {job_id} still {j.status} after {give_up_s} s")

    def urdf(self, job_id: str) -> str:
        raw, _ = self._send("GET", f"/api/jobs/{job_id}/export?format=urdf")
        return raw.decode()


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--url", default="http://127.0.0.1:8080")
    p.add_argument("--token", default=os.environ.get("KINCAL_TOKEN"))
    p.add_argument("--data", required=True, help="calibration CSV (q1..qn,x,y,z; degrees, mm)")
    p.add_argument("--robot", default="HP20D")
    p.add_argument("--model", default="dh-")
    p.add_argument("--calibrate-tool", action="store_true")
    p.add_argument("--urdf", required=True, help="where to write the calibrated URDF")
    a = p.parse_args(argv)

    c = Client(a.url, a.token)
    try:
        with open(a.data, "rb") as f:
            ds = c.upload_csv(f.read(), os.path.basename(a.data))
        print(f"dataset {ds.id}: {ds.kind}, {ds.points} points, {ds.joints} joints")
        job = c.submit(ds, a.robot, a.model, a.calibrate_tool)
        print(f"job {job.id}: {job.status}")
        job = c.wait(job.id)
        if job.status != "succeeded":
            print(f"job {job.id} {job.status}: {job.error}", file=sys.stderr)
            return 1
        r = job.result or {}
        print(f"job {job.id}: succeeded, rms {r['rms_before_mm']:.4f} -> {r['rms_after_mm']:.4f} mm")
        urdf = c.urdf(job.id)
        with open(a.urdf, "w", encoding="utf-8") as f:
            f.write(urdf)
        print(f"wrote {a.urdf} ({len(urdf)} bytes)")
        return 0
    except ApiError as e:
        print(f"kincal: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
