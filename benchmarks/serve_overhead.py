"""The service's added latency per request against ``rtdepth bench`` of the same model on the same backend.

For each backend (``--backends``, default ``torch,onnxruntime``), side by side in one run:

- **bench**: what ``rtdepth bench MODEL --backend B --threads T`` times — ``runtime.forward`` of the runtime
  :func:`rtdepth.deploy.bench.build_runtime` builds, on a 256×192 input;
- **service**: ``rtdepth serve MODEL --backend B --threads T`` in a subprocess (a real uvicorn server on
  127.0.0.1, its own interpreter), one httpx client posting a 256×192 PNG (the model's native size, so no
  resize is involved) to ``/v1/depth?format=F`` sequentially, for each format in ``--formats``; the client's
  wall time from send to the last byte received.

The two are measured in pairs (one ``forward`` of the bench runtime, built in this process as ``rtdepth bench
--in-process`` builds it, then one request), so a change in the machine's load (other jobs on a shared CPU)
falls on both. Reported: the medians, the overhead (median of the per-pair ``service − bench``) and the ratio
(median of ``service / bench − 1``; the goal: ≤ 15 %), plus the server's own split of a request (``X-Decode-Ms``,
``X-Inference-Ms``, ``X-Latency-Ms``). The table goes into docs/SERVE.md between its markers.

    python benchmarks/serve_overhead.py [--backends torch,onnxruntime --threads 1 --formats png16,npy]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from common import DOCS, REPO, RESULTS, host, host_line, publish

MODEL = "speed_synth_indoor"
SECTION = "serve_overhead"  # the generated section of docs/SERVE.md (common.publish)


def _start_server(backend: str | None, threads: int, src: Path | None = None) -> tuple[subprocess.Popen, str]:
    """``rtdepth serve MODEL --backend B --threads T`` on a free port (``backend=None``: the service around an
    instant model, :func:`instant_server`) in a subprocess, the package from ``src`` (default: this checkout's
    ``src/``); ``(process, url)`` once ``/healthz`` answers."""
    import httpx

    from rtdepth.serve.server import bind_socket

    sock = bind_socket("127.0.0.1", 0)
    port = sock.getsockname()[1]
    sock.close()
    env = {**os.environ, "PYTHONPATH": str(src) if src is not None else
           str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""), "OMP_NUM_THREADS": str(threads)}
    if backend is None:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--instant-server", str(port)]
    else:
        cmd = [sys.executable, "-m", "rtdepth.cli", "serve", MODEL, "--port", str(port), "--backend", backend,
               "--threads", str(threads), "--log-level", "warning"]
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 300
    while True:
        try:
            if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                return proc, url
        except httpx.TransportError:
            pass
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError(f"rtdepth serve did not start: {proc.stderr.read().decode()[-2000:]}")
        time.sleep(0.2)


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (all its threads) from ``/proc/PID/stat``."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _requests(client, body: bytes, fmt: str, n: int) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {"client": [], "server": [], "inference": [], "decode": []}
    for _ in range(n):
        t = time.perf_counter()
        r = client.post("/v1/depth", params={"format": fmt}, content=body, headers={"content-type": "image/png"})
        _ = r.content
        dt = (time.perf_counter() - t) * 1e3
        if r.status_code != 200:
            raise RuntimeError(f"/v1/depth?format={fmt}: {r.status_code} {r.text[:200]}")
        out["client"].append(dt)
        out["server"].append(float(r.headers["x-latency-ms"]))
        out["inference"].append(float(r.headers["x-inference-ms"]))
        out["decode"].append(float(r.headers["x-decode-ms"]))
    return out


def measure(backend: str, threads: int, formats: list[str], body: bytes, runs: int) -> dict:
    """Paired samples: each request is preceded by one timed ``forward`` of the bench runtime, so both see
    the same machine load; the overhead is the median of the per-pair differences."""
    import httpx
    import torch

    from rtdepth.deploy.bench import build_runtime
    from rtdepth.models.assets import resolve_model_path

    load0 = os.getloadavg()[0]
    rt = build_runtime(resolve_model_path(MODEL), threads=threads, backend=backend)
    x = torch.rand(1, 3, *rt.input_size, generator=torch.Generator().manual_seed(0))  # as time_runtime
    proc, url = _start_server(backend, threads)
    bench = {f: [] for f in formats}
    bench_cpu = {f: 0.0 for f in formats}
    server_cpu = {f: 0.0 for f in formats}
    service = {f: {"client": [], "server": [], "inference": [], "decode": []} for f in formats}
    try:
        with httpx.Client(base_url=url, timeout=120) as c:
            runtime = c.get("/v1/models").json()["models"][0]["runtime"]
            for _ in range(10):  # warm-up
                rt.forward(x)
            for f in formats:
                _requests(c, body, f, 5)
            for f in formats:
                for _ in range(runs):
                    c0, t = time.process_time(), time.perf_counter()
                    rt.forward(x)
                    bench[f].append((time.perf_counter() - t) * 1e3)
                    bench_cpu[f] += time.process_time() - c0
                    s0 = _cpu_s(proc.pid)
                    for k, v in _requests(c, body, f, 1).items():
                        service[f][k].extend(v)
                    server_cpu[f] += _cpu_s(proc.pid) - s0
    finally:
        proc.terminate()
        proc.wait(30)
        rt.close()
    rows = []
    for f in formats:
        b, s_ = np.asarray(bench[f]), np.asarray(service[f]["client"])
        rows.append({"format": f, "bench_p50_ms": float(np.median(b)), "service_p50_ms": float(np.median(s_)),
                     "overhead_ms": float(np.median(s_ - b)), "ratio": float(np.median(s_ / b - 1.0)),
                     "server_p50_ms": float(np.median(service[f]["server"])),
                     "server_inference_p50_ms": float(np.median(service[f]["inference"])),
                     "server_decode_p50_ms": float(np.median(service[f]["decode"])), "pairs": len(b),
                     "bench_cpu_ms": bench_cpu[f] / len(b) * 1e3, "server_cpu_ms": server_cpu[f] / len(b) * 1e3})
    return {"backend": backend, "threads": threads, "runtime": runtime, "bench_runtime": rt.name, "rows": rows,
            "load_average_1min": [load0, os.getloadavg()[0]]}


def spin_check(threads: int = 2, calls: int = 40, gap_s: float = 0.005) -> dict:
    """ONNX Runtime with and without intra-op spin-waiting (the service's ``NO_SPIN``), ``threads`` threads,
    ``gap_s`` idle between calls as between a service's requests: wall p50 per call and CPU per call."""
    import torch

    from rtdepth.deploy.runtime import load_runtime
    from rtdepth.deploy.backends.onnxruntime import NO_SPIN
    from rtdepth.serve.models import load_model

    base, _ = load_model(MODEL, "onnxruntime", threads=threads)
    x = torch.rand(1, 3, *base.input_size, generator=torch.Generator().manual_seed(0))
    out: dict[str, dict[str, list[float]]] = {"spin": {"wall": [], "cpu": []}, "no spin": {"wall": [], "cpu": []}}
    for _ in range(2):  # alternate, so a change of load falls on both
        for name, cfg in (("spin", None), ("no spin", NO_SPIN)):
            rt = load_runtime(base.path, threads=threads, **({"session_config": cfg} if cfg else {}))
            for _ in range(5):
                rt.forward(x)
            c0 = time.process_time()
            for _ in range(calls):
                t = time.perf_counter()
                rt.forward(x)
                out[name]["wall"].append((time.perf_counter() - t) * 1e3)
                time.sleep(gap_s)
            out[name]["cpu"].append((time.process_time() - c0) / calls * 1e3)
            rt.close()
    base.close()
    return {"threads": threads, "gap_ms": gap_s * 1e3, "calls": 2 * calls,
            **{name: {"wall_p50_ms": float(np.median(v["wall"])), "cpu_ms_per_call": float(np.mean(v["cpu"]))}
               for name, v in out.items()}}


def _instant_model():
    """A stand-in that costs nothing: a constant depth at the network's output size (64×48 for 256×192)."""
    import torch

    class Instant(torch.nn.Module):
        input_size = (192, 256)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.full((x.shape[0], 1, 48, 64), 2.0)

    return Instant().eval()


def instant_server(port: int) -> None:
    """The service (``serve_forever``, as ``rtdepth serve`` runs it) around an instant model: what a request
    costs the server when the model costs nothing."""
    from rtdepth.serve import ServeConfig, create_app, serve_forever

    config = ServeConfig()
    serve_forever(create_app([("instant", _instant_model())], config), config, "127.0.0.1", port,
                  log_level="warning")


def floor_check(body: bytes, formats: list[str], runs: int, compare: Path | None = None) -> dict:
    """Server CPU per request (``/proc/PID/stat``) and the client's wall p50 of the service around an instant
    model (:func:`instant_server`), for ``GET /healthz`` and ``POST /v1/depth?format=F``; with ``compare`` (the
    ``src/`` of another checkout, e.g. the code before a change) the same service of that code too, the two
    asked in turn request by request, so the machine's load falls on both alike."""
    import httpx

    trees = {"this": None, **({"compare": compare} if compare is not None else {})}
    servers = {label: _start_server(None, 1, src) for label, src in trees.items()}
    out: dict[str, dict[str, dict[str, float]]] = {label: {} for label in trees}
    clients = {label: httpx.Client(base_url=url, timeout=60) for label, (_, url) in servers.items()}
    try:
        for name in ["healthz", *formats]:
            def call(c: httpx.Client, name: str = name) -> httpx.Response:
                if name == "healthz":
                    return c.get("/healthz")
                return c.post("/v1/depth", params={"format": name}, content=body,
                              headers={"content-type": "image/png"})

            cpu = dict.fromkeys(trees, 0.0)
            wall: dict[str, list[float]] = {label: [] for label in trees}
            for label in trees:
                for _ in range(10):
                    call(clients[label])
            for _ in range(runs):
                for label, (proc, _) in servers.items():
                    c0, t = _cpu_s(proc.pid), time.perf_counter()
                    r = call(clients[label])
                    _ = r.content
                    wall[label].append((time.perf_counter() - t) * 1e3)
                    cpu[label] += _cpu_s(proc.pid) - c0
                    if r.status_code != 200:
                        raise RuntimeError(f"instant service ({label}) {name}: {r.status_code} {r.text[:200]}")
            for label in trees:
                out[label][name] = {"server_cpu_ms": cpu[label] / runs * 1e3,
                                    "client_p50_ms": float(np.median(wall[label]))}
    finally:
        for c in clients.values():
            c.close()
        for proc, _ in servers.values():
            proc.terminate()
            proc.wait(30)
    return {"runs": runs, "compare_src": None if compare is None else str(compare), **out}


def _median_ms(fn, runs: int) -> float:
    """Median CPU time of ``fn()`` in this thread (``time.thread_time``: what other jobs' load does not add)."""
    for _ in range(10):
        fn()
    ts = []
    for _ in range(runs):
        t = time.thread_time()
        fn()
        ts.append(time.thread_time() - t)
    return float(np.median(ts) * 1e3)


def stage_check(body: bytes, runs: int = 300) -> dict:
    """Median CPU times (ms, one thread, in this process) of what a request computes besides the model: the
    upload's decode (header probe + pixels; the same frame as JPEG), the statistics, the predict contract's
    glue around an instant stand-in model (:func:`_instant_model`), the encodings, ``run_prediction`` of the
    stand-in (all of the worker thread's part of a request but the model), and ``run_prediction`` of the
    ONNX Runtime model beside its ``forward`` alone."""
    import torch

    from rtdepth.data.camera import assumed_camera
    from rtdepth.models.predict import predict_depth
    from rtdepth.serve.config import ServeConfig
    from rtdepth.serve.encode import color_bytes, depth_stats, npy_bytes, png16_bytes
    from rtdepth.serve.extras import Extras
    from rtdepth.serve.images import decode_image, probe
    from rtdepth.serve.models import ServedModel, load_model
    from rtdepth.serve.predict import image_tensor, run_prediction

    torch.set_num_threads(1)
    config, extras, camera = ServeConfig(), Extras(), assumed_camera()
    rgb = decode_image(body, "upload", config)
    jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    model, _ = load_model(MODEL, "onnxruntime", threads=1)
    depth = predict_depth(model, [image_tensor(rgb)], camera)[0][0].numpy()  # a real depth map to encode
    served = ServedModel("model", model, MODEL)
    x = torch.rand(1, 3, *model.input_size, generator=torch.Generator().manual_seed(0))
    with_model = {"forward_ms": _median_ms(lambda: model.forward(x), runs // 3),
                  "worker_model_ms": _median_ms(lambda: run_prediction(served, body, "upload", config, extras, False,
                                                                       False, None, camera), runs // 3)}
    model.close()
    instant = ServedModel("instant", _instant_model(), "instant")
    out = {"decode_png_ms": _median_ms(lambda: decode_image(body, "upload", config), runs),
           "probe_ms": _median_ms(lambda: probe(body, "upload", config), runs),
           "decode_jpeg_ms": _median_ms(lambda: decode_image(jpeg, "upload", config), runs),
           "tensor_ms": _median_ms(lambda: image_tensor(rgb), runs),
           "glue_ms": _median_ms(lambda: predict_depth(instant.model, [image_tensor(rgb)], camera), runs),
           "stats_ms": _median_ms(lambda: depth_stats(depth), runs),
           "png16_ms": _median_ms(lambda: png16_bytes(depth), runs),
           "npy_ms": _median_ms(lambda: npy_bytes(depth), runs),
           "color_ms": _median_ms(lambda: color_bytes(depth), runs),
           "worker_instant_ms": _median_ms(lambda: run_prediction(instant, body, "upload", config, extras, False,
                                                                   False, None, camera), runs)}
    out.update(with_model, png16_bytes=len(png16_bytes(depth)), npy_bytes=len(npy_bytes(depth)),
               color_bytes=len(color_bytes(depth)), jpeg_upload_bytes=len(jpeg), png_upload_bytes=len(body),
               runs=runs)
    return out


def section(results: list[dict], command: str, machine: str, spin: dict | None = None,
            stages: dict | None = None, floor: dict | None = None) -> str:
    loads = [v for r in results for v in r["load_average_1min"]]
    lines = [f"Measured by `{command}` on {machine}; server and `bench` with {results[0]['threads']} intra-op "
             f"thread(s), model `{MODEL}` at its native 256×192 (a 256×192 PNG upload), one client posting "
             f"sequentially over HTTP on 127.0.0.1; medians of {results[0]['rows'][0]['pairs']} pairs; the 1-minute "
             f"load average of the shared machine went from {min(loads):.1f} to {max(loads):.1f} during the run "
             f"(other jobs on the 2 cores), which moves the wall-clock columns but not the CPU ones. *bench*: "
             f"`rtdepth bench {MODEL} --backend B --threads T` (runtime.forward alone), one call before each "
             f"request, in this script's process, which like the server keeps freed memory (`rtdepth.serve.heap`: "
             f"without it glibc's page faults add to a PyTorch forward, by the allocator's history); *added*: the "
             f"median of the per-pair differences; *service*: the client's send-to-last-byte "
             f"time of `POST /v1/depth` (upload, decode, inference, statistics, encoding, HTTP); *CPU per call*: the "
             f"bench process's CPU time per `forward` and the server process's (all threads, `/proc/PID/stat`, "
             f"10 ms ticks summed over the requests) per request, and what the service adds, also as a share of "
             f"bench's — the load-robust columns.",
             "",
             "| backend | format | bench p50 (ms) | service p50 (ms) | added (ms) | added / bench | "
             "in the server: decode / inference / total (ms) | CPU per call: bench / server (ms) | "
             "CPU added (ms) | CPU added / bench |",
             "|---|---|---:|---:|---:|---:|---|---|---:|---:|"]
    for r in results:
        for row in r["rows"]:
            cpu_added = row["server_cpu_ms"] - row["bench_cpu_ms"]
            lines.append(f"| {r['backend']} | {row['format']} | {row['bench_p50_ms']:.1f} | {row['service_p50_ms']:.1f} "
                         f"| {row['overhead_ms']:.1f} | {row['ratio']:+.0%} | {row['server_decode_p50_ms']:.1f} / "
                         f"{row['server_inference_p50_ms']:.1f} / {row['server_p50_ms']:.1f} | {row['bench_cpu_ms']:.1f} / "
                         f"{row['server_cpu_ms']:.1f} | {cpu_added:+.1f} | {cpu_added / row['bench_cpu_ms']:+.0%} |")
    if spin is not None:
        lines += ["", f"ONNX Runtime's intra-op spin-waiting ({spin['threads']} threads, {spin['gap_ms']:.0f} ms "
                      f"idle between {spin['calls']} calls, in one process): spinning "
                      f"{spin['spin']['wall_p50_ms']:.1f} ms wall p50 and {spin['spin']['cpu_ms_per_call']:.1f} ms "
                      f"CPU per call; without (`session.intra_op.allow_spinning=0`, what the service sets) "
                      f"{spin['no spin']['wall_p50_ms']:.1f} ms and {spin['no spin']['cpu_ms_per_call']:.1f} ms."]
    if floor is not None:
        fl = floor
        names = [k for k in fl["this"] if k != "healthz"]

        def cpu_line(label: str) -> str:
            return (", ".join(f"`{f}` {fl[label][f]['server_cpu_ms']:.2f} ms" for f in names)
                    + f", `GET /healthz` {fl[label]['healthz']['server_cpu_ms']:.2f} ms")

        lines += ["", f"The service around an instant model (a constant depth map, so the server's CPU is the "
                      f"service's own; {fl['runs']} requests each): server CPU per request {cpu_line('this')}; "
                      f"client p50 " + ", ".join(f"`{f}` {fl['this'][f]['client_p50_ms']:.2f} ms" for f in names)
                      + f", `/healthz` {fl['this']['healthz']['client_p50_ms']:.2f} ms."
                      + (f" The same service of the code before (`--compare-src`, asked in turn with this one, "
                         f"request by request): {cpu_line('compare')}." if "compare" in fl else "")]
    if stages is not None:
        st = stages
        lines += ["", f"What a request computes besides the model (median CPU times of {st['runs']} calls in one "
                      f"process, one thread): the upload's decode {st['decode_png_ms']:.2f} ms (PNG, {st['png_upload_bytes']} "
                      f"bytes; of it the header probe {st['probe_ms']:.2f} ms; the same frame as a "
                      f"{st['jpeg_upload_bytes']}-byte JPEG {st['decode_jpeg_ms']:.2f} ms), the input tensor "
                      f"{st['tensor_ms']:.2f} ms, the predict contract's glue around an instant model (the "
                      f"64×48 output resized to the image) {st['glue_ms']:.2f} ms, the statistics "
                      f"{st['stats_ms']:.2f} ms, the encoding: png16 {st['png16_ms']:.2f} ms "
                      f"({st['png16_bytes'] / 1024:.1f} KiB), npy {st['npy_ms']:.2f} ms "
                      f"({st['npy_bytes'] / 1024:.1f} KiB), colour {st['color_ms']:.2f} ms "
                      f"({st['color_bytes'] / 1024:.1f} KiB); the worker's whole part of a request with an instant "
                      f"model (`run_prediction`, npy not encoded) {st['worker_instant_ms']:.2f} ms; with the ONNX "
                      f"Runtime model {st['worker_model_ms']:.2f} ms against {st['forward_ms']:.2f} ms for its "
                      f"`forward` alone, i.e. {st['worker_model_ms'] - st['forward_ms']:.2f} ms besides the model "
                      f"(the model between a request's decode and statistics runs slower than back to back)."]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backends", default="torch,onnxruntime")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--formats", default="png16,npy")
    ap.add_argument("--runs", type=int, default=100, help="pairs (bench call + request) per format")
    ap.add_argument("--json", type=Path, default=RESULTS / "serve_overhead.json")
    ap.add_argument("--doc", type=Path, default=DOCS / "SERVE.md")
    ap.add_argument("--no-doc", action="store_true", help="print the table only")
    ap.add_argument("--no-spin-check", action="store_true", help="skip the ONNX Runtime spin-wait comparison")
    ap.add_argument("--no-stages", action="store_true", help="skip the in-process timings of the request's stages "
                    "and the service around an instant model")
    ap.add_argument("--compare-src", type=Path, help="the src/ of another checkout (e.g. before a change): its "
                    "instant-model service is measured in turn with this one")
    ap.add_argument("--instant-server", type=int, metavar="PORT", help=argparse.SUPPRESS)  # floor_check's server
    args = ap.parse_args()
    if args.instant_server is not None:
        instant_server(args.instant_server)
        return 0
    from rtdepth.data.synthetic import SequenceRenderer
    from rtdepth.serve.heap import keep_freed_memory
    from rtdepth.utils import write_json_atomic

    keep_freed_memory()  # as the server does: the bench side then pays no page faults either (glibc's defaults
    # cost a PyTorch forward ~4000 of them, depending on the allocator's history), so the baseline is its best

    frame = SequenceRenderer("indoor", 4, (192, 256), seed=5).frame(1)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    body = buf.tobytes()
    formats = [f.strip() for f in args.formats.split(",") if f.strip()]
    results = []
    for backend in (b.strip() for b in args.backends.split(",") if b.strip()):
        r = measure(backend, args.threads, formats, body, args.runs)
        results.append(r)
        for row in r["rows"]:
            print(f"{backend} {row['format']}: bench {row['bench_p50_ms']:.1f} ms, service {row['service_p50_ms']:.1f} ms "
                  f"(+{row['overhead_ms']:.1f} ms, {row['ratio']:+.0%})", file=sys.stderr)
    spin = None if args.no_spin_check else spin_check()
    stages = None if args.no_stages else stage_check(body)
    floor = None if args.no_stages else floor_check(body, formats, 3 * args.runs, args.compare_src)
    command = "python benchmarks/serve_overhead.py" + ("".join(f" {a}" for a in sys.argv[1:]))
    machine = host_line(args.threads)
    write_json_atomic(args.json, {"command": command, "host": host(args.threads), "model": MODEL,
                                  "upload_bytes": len(body), "results": results, "spin_check": spin,
                                  "stages": stages, "instant_service": floor})
    publish(section(results, command, machine, spin, stages, floor), None if args.no_doc else args.doc, SECTION)
    return 0


if __name__ == "__main__":
    sys.exit(main())
