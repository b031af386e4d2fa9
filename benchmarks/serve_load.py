"""Load test of ``rtdepth serve``: N requests from C concurrent clients over real HTTP (docs/BENCHMARKS.md).

Starts ``rtdepth serve`` with the shipped model in a subprocess on a free port (so the clients do not share
the server's interpreter), posts a 256x192 synthetic indoor PNG to ``/v1/depth?format=png16`` from C threads
(one httpx client each) until N requests are done, and reports client-side latency p50/p90/p99, throughput,
the time in the server (``X-Latency-Ms``: queueing, decoding, inference, encoding), the inference time
(median of ``X-Inference-Ms``) and errors (any non-200 or a body that is not a PNG), for each
``--runs`` entry (server workers × concurrent clients) side by side in one run.

    python benchmarks/serve_load.py [--requests 200 --runs 1x1,1x8,2x8 --backend onnxruntime]   (WORKERSxCLIENTS)
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
from common import host, host_line

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "src" / "rtdepth" / "assets" / "models" / "speed_synth_indoor"


def _run(body: bytes, workers: int, requests: int, clients: int, queue: int, backend: str | None = None) -> dict:
    import httpx

    from rtdepth.serve.server import bind_socket

    sock = bind_socket("127.0.0.1", 0)
    port = sock.getsockname()[1]
    sock.close()
    env = {**os.environ, "PYTHONPATH": str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "rtdepth.cli", "serve", str(MODEL), "--port", str(port),
                             "--workers", str(workers), "--queue", str(queue), "--log-level", "warning",
                             *(["--backend", backend] if backend else [])],
                            env=env, stderr=subprocess.PIPE)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"server did not start: {proc.stderr.read().decode()}")
            time.sleep(0.2)
        with httpx.Client(base_url=url, timeout=120) as c:  # warm-up
            for _ in range(3):
                c.post("/v1/depth", content=body, headers={"content-type": "image/png"})
        lock = threading.Lock()
        counter = iter(range(requests))
        lat, inf, server, errors = [], [], [], []

        def client() -> None:
            with httpx.Client(base_url=url, timeout=120) as c:
                while True:
                    with lock:
                        i = next(counter, None)
                    if i is None:
                        return
                    t = time.perf_counter()
                    try:
                        r = c.post("/v1/depth", params={"format": "png16"}, content=body,
                                   headers={"content-type": "image/png"})
                        ok = r.status_code == 200 and r.content[:4] == b"\x89PNG"
                    except httpx.HTTPError as err:
                        ok, r = False, err
                    dt = (time.perf_counter() - t) * 1e3
                    with lock:
                        if ok:
                            lat.append(dt)
                            inf.append(float(r.headers["x-inference-ms"]))
                            server.append(float(r.headers["x-latency-ms"]))
                        else:
                            errors.append(str(getattr(r, "status_code", r)))

        load_before = os.getloadavg()[0]
        t0 = time.perf_counter()
        threads = [threading.Thread(target=client) for _ in range(clients)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t0
    finally:
        proc.terminate()
        proc.wait(30)
    p50, p90, p99 = np.percentile(lat, [50, 90, 99]) if lat else (float("nan"),) * 3
    return {"workers": workers, "queue": queue, "requests": requests, "clients": clients, "ok": len(lat),
            "errors": len(errors), "error_samples": errors[:5], "p50_ms": float(p50), "p90_ms": float(p90),
            "p99_ms": float(p99), "throughput_rps": len(lat) / wall, "wall_s": wall,
            "server_inference_ms_median": float(np.median(inf)) if inf else float("nan"),
            "server_latency_p50_ms": float(np.percentile(server, 50)) if server else float("nan"),
            "server_latency_p99_ms": float(np.percentile(server, 99)) if server else float("nan"),
            "server_exit_code": proc.returncode,
            "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=200)
    ap.add_argument("--runs", default="1x1,1x8,2x8", help="comma list of WORKERSxCLIENTS")
    ap.add_argument("--queue", type=int, default=32)
    ap.add_argument("--backend", default=None, help="rtdepth serve --backend (default: the model's own, PyTorch)")
    ap.add_argument("--json", type=Path, default=REPO / "benchmarks" / "results" / "serve_load.json")
    args = ap.parse_args()
    from rtdepth.data.synthetic import SequenceRenderer
    from rtdepth.utils import write_json_atomic

    frame = SequenceRenderer("indoor", 4, (192, 256), seed=5).frame(1)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    body = buf.tobytes()
    runs = []
    for spec in args.runs.split(","):
        w, n = (int(x) for x in spec.split("x"))
        r = _run(body, w, args.requests, n, args.queue, args.backend)
        runs.append(r)
        print(f"workers={w} clients={n}: {r['ok']}/{args.requests} ok, {r['errors']} errors, p50 {r['p50_ms']:.0f} ms, "
              f"p99 {r['p99_ms']:.0f} ms, {r['throughput_rps']:.2f} req/s", file=sys.stderr)
    out = {"command": "python benchmarks/serve_load.py " + " ".join(sys.argv[1:]),
           "model": "speed_synth_indoor (shipped), input 256x192 PNG, format=png16",
           "backend": args.backend or "the model's own (PyTorch eager)",
           "machine": host_line(1, "shared with other jobs; server torch threads 1 per worker (OMP_NUM_THREADS=1); "
                                   "clients in another process"), "host": host(1),
           "upload_bytes": len(body), "runs": runs}
    write_json_atomic(args.json, out)
    print("| workers | requests × clients | errors | p50 (ms) | p90 (ms) | p99 (ms) | throughput (req/s) | "
          "in the server p50 / p99 (ms) | inference median (ms) | load average (before, after) |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---|")
    for r in runs:
        print(f"| {r['workers']} | {r['requests']} × {r['clients']} | {r['errors']} | {r['p50_ms']:.0f} | "
              f"{r['p90_ms']:.0f} | {r['p99_ms']:.0f} | {r['throughput_rps']:.2f} | "
              f"{r['server_latency_p50_ms']:.0f} / {r['server_latency_p99_ms']:.0f} | "
              f"{r['server_inference_ms_median']:.0f} | {r['load_average_1min'][0]:.1f}, "
              f"{r['load_average_1min'][1]:.1f} |")
    return 0 if all(r["errors"] == 0 for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
