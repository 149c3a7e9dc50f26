"""Load benchmark: many distinct small jobs from concurrent clients against 2 workers.

Starts its own stack (a private redis-server, 2 `taskgrasp worker` processes, the API via
`taskgrasp serve --workers 0`), then ``--clients`` threads, each with its own HTTP client, submit
``--jobs`` distinct small jobs (distinct seeds) between them and follow each job's SSE stream to
its ``result``. Afterwards it checks that every job succeeded exactly once and none was lost or
duplicated: one stored result per job and no stray one, one RQ result per job, every job in RQ's
finished registry and none in the failed, started or queued ones, ``attempt == 1``, one
``result`` event per stream.

Latency = submit → ``result`` event at the client (includes waiting in the queue).

Run: ``python bench/bench_load.py`` (prints a table, writes bench/results/load.json).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import redis
from bench_service import stack  # beside this file: the same private deployment
from rq import Queue
from rq.registry import FailedJobRegistry, FinishedJobRegistry, StartedJobRegistry
from rq.serializers import JSONSerializer

log = logging.getLogger("bench.load")

RESULTS = Path(__file__).resolve().parent / "results" / "load.json"
EXAMPLE = "tweezers"
SMALL = {"sampling": {"num_grasps": 10}, "robustness": {"num_perturbations": 10}}
#: Seconds a client waits before resubmitting after a 429 without Retry-After.
BACKOFF_S = 1.0


def _events_until_end(http: httpx.Client, job_id: str) -> list[str]:
    """Event names of the job's SSE stream, until the server ends it."""
    names = []
    with http.stream("GET", f"/v1/jobs/{job_id}/events", timeout=600) as r:
        r.raise_for_status()
        for line in r.iter_lines():
            if line.startswith("event:"):
                names.append(line[6:].strip())
    return names


def _one_job(base: str, spec: dict, local: threading.local, headers: dict[str, str]) -> dict[str, Any]:
    """Submit one spec and follow it to its end; the job's id, outcome and latency, s."""
    if not hasattr(local, "http"):
        local.http = httpx.Client(base_url=base, timeout=60, headers=headers)
    http = local.http
    t0 = time.monotonic()
    while True:
        r = http.post("/v1/jobs", json=spec)
        if r.status_code != 429:
            break
        time.sleep(float(r.headers.get("Retry-After", BACKOFF_S)))
    r.raise_for_status()
    job_id = r.json()["id"]
    names = _events_until_end(http, job_id)
    latency = time.monotonic() - t0
    return {"id": job_id, "events": names, "latency_s": latency}


def run_load(base: str, redis_url: str, queue: str, store_dir: Path, jobs: int, clients: int,
             seed0: int = 0, headers: dict[str, str] | None = None) -> dict[str, Any]:
    """Run ``jobs`` distinct small jobs from ``clients`` threads and audit what happened to them.

    Returns
    -------
    dict
        ``jobs, clients, wall_s, jobs_per_s, latency_s`` (p50, p95, max) and ``audit``: counts
        of jobs ``succeeded_once``, ``lost``, ``duplicated``, ``failed``, and the problems found
        (``problems``: list of str, empty when all is well).
    """
    headers = headers or {}
    with httpx.Client(base_url=base, timeout=60, headers=headers) as http:
        mesh = http.post(f"/v1/examples/{EXAMPLE}/mesh").json()
        task = http.get(f"/v1/examples/{EXAMPLE}/task").json()
    specs = [{**task, **SMALL, "mesh_id": mesh["id"], "sampling": {**SMALL["sampling"], "seed": seed0 + i}}
             for i in range(jobs)]
    local = threading.local()
    t0 = time.monotonic()
    with ThreadPoolExecutor(clients) as pool:
        runs = list(pool.map(lambda s: _one_job(base, s, local, headers), specs))
    wall = time.monotonic() - t0
    lat = np.array([r["latency_s"] for r in runs])
    summary = {
        "jobs": jobs, "clients": clients, "wall_s": wall, "jobs_per_s": jobs / wall,
        "latency_s": {"p50": float(np.percentile(lat, 50)), "p95": float(np.percentile(lat, 95)),
                      "max": float(lat.max())},
        "audit": audit(base, redis_url, queue, store_dir, runs, headers),
    }
    return summary


#: Longest wait for RQ's registries to settle before the audit, s.
SETTLE_S = 10.0


def audit(base: str, redis_url: str, queue: str, store_dir: Path, runs: list[dict],
          headers: dict[str, str]) -> dict[str, Any]:
    """Check every run's job succeeded exactly once, from the API, the store and RQ's registries."""
    r = redis.Redis.from_url(redis_url)
    q = Queue(queue, connection=r, serializer=JSONSerializer)
    # RQ files a job as finished just after its function returned, i.e. a few ms after the job's
    # result event reached its client: give the last jobs' bookkeeping a moment (bounded).
    deadline = time.monotonic() + SETTLE_S
    while (StartedJobRegistry(queue=q).count or q.count) and time.monotonic() < deadline:
        time.sleep(0.05)
    finished = set(FinishedJobRegistry(queue=q).get_job_ids())
    failed = set(FailedJobRegistry(queue=q).get_job_ids())
    started = set(StartedJobRegistry(queue=q).get_job_ids())
    queued = set(q.get_job_ids())
    stored = {p.stem for p in (store_dir / "results").glob("*.json")}
    ids = [run["id"] for run in runs]
    problems: list[str] = []
    if len(set(ids)) != len(ids):
        problems.append(f"{len(ids) - len(set(ids))} specs got the id of another")
    lost = duplicated = bad = 0
    with httpx.Client(base_url=base, timeout=60, headers=headers) as http:
        for run in runs:
            job_id = run["id"]
            body = http.get(f"/v1/jobs/{job_id}").json()
            rq_results = r.xlen(f"rq:results:{job_id}")
            if job_id not in stored or http.get(f"/v1/jobs/{job_id}/result").status_code != 200:
                lost += 1
                problems.append(f"{job_id}: no stored result")
            if body.get("attempt") != 1 or rq_results != 1 or run["events"].count("result") != 1:
                duplicated += 1
                problems.append(f"{job_id}: attempt {body.get('attempt')}, {rq_results} RQ results, "
                                f"{run['events'].count('result')} result events")
            elsewhere = [name for name, reg in (("failed", failed), ("started", started), ("queued", queued))
                         if job_id in reg]
            if body.get("status") != "succeeded" or job_id not in finished or elsewhere:
                bad += 1
                problems.append(f"{job_id}: status {body.get('status')}, in RQ's finished registry: "
                                f"{job_id in finished}, also in: {elsewhere}")
    bad_ids = {p.split(":")[0] for p in problems}
    return {"succeeded_once": len([i for i in ids if i not in bad_ids]), "lost": lost,
            "duplicated": duplicated, "failed": bad, "stray_results": len(stored - set(ids)),
            "problems": problems}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print a table, write bench/results/load.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=200)
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("httpx").setLevel(logging.WARNING)
    with tempfile.TemporaryDirectory() as tmp, stack(args.workers, Path(tmp)) as (base, redis_url):
        out = run_load(base, redis_url, "taskgrasp", Path(tmp) / "store", args.jobs, args.clients)
    out.update(workers=args.workers, machine={"cores": os.cpu_count(), "python": platform.python_version(),
                                              "load_average": os.getloadavg()})
    a, lat = out["audit"], out["latency_s"]
    rows = [
        ("jobs / clients / workers", f"{args.jobs} / {args.clients} / {args.workers}"),
        ("succeeded exactly once", f"{a['succeeded_once']} / {args.jobs}"),
        ("lost / duplicated / failed / stray results", f"{a['lost']} / {a['duplicated']} / {a['failed']} / "
                                                        f"{a['stray_results']}"),
        ("latency p50 / p95 / max (submit → result event)", f"{lat['p50']:.2f} / {lat['p95']:.2f} / "
                                                              f"{lat['max']:.2f} s"),
        ("wall clock, throughput", f"{out['wall_s']:.1f} s, {out['jobs_per_s']:.1f} jobs/s"),
        ("load average after", " ".join(f"{x:.1f}" for x in out["machine"]["load_average"])),
    ]
    print("| measure | value |\n|---|---|")
    for k, v in rows:
        print(f"| {k} | {v} |")
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    return 0 if not a["problems"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
