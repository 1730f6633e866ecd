#!/usr/bin/env python3
"""The performance record's ratios against the issue's targets, from the
JSON files scripts/perf-service.sh wrote in one run. Prints markdown.
Usage: scripts/perf-summary.py OUT_DIR"""
import json
import os
import sys


def load(out, name):
    path = os.path.join(out, name)
    return json.load(open(path)) if os.path.exists(path) else None


def verdict(ok):
    return "met" if ok else "**missed**"


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: perf-summary.py OUT_DIR")
    out = sys.argv[1]
    cap = load(out, "engine_capacity.json")
    cap2 = load(out, "engine_capacity_2.json")
    engine_fps = max(c["frames_per_s"] for c in (cap, cap2) if c) if (cap or cap2) else None
    dds = load(out, "dds_rtt.json")
    single = load(out, "single.json")
    ramp = load(out, "ramp.json")
    half = load(out, "half.json")
    fleet = load(out, "fleet64.json")
    rows = []
    for t in (1, 2):
        torch = load(out, f"torch_t{t}.json")
        if not torch:
            continue
        on, exact, clip = torch["rows"]
        rows.append((f"engine online step vs libtorch eager (window), {t} thread(s)",
                     f"{on['speedup']:.2f}x ({on['engine_ms']:.3f} vs {on['torch_ms']:.3f} ms)",
                     ">= 10x", verdict(on["speedup"] >= 10)))
        rows.append((f"engine online step vs libtorch eager (exact, history of 150), {t} thread(s)",
                     f"{exact['speedup']:.2f}x ({exact['engine_ms']:.3f} vs {exact['torch_ms']:.3f} ms)",
                     ">= 10x", verdict(exact["speedup"] >= 10)))
        rows.append((f"engine offline 150-frame clip vs libtorch eager, {t} thread(s)",
                     f"{clip['speedup']:.2f}x ({clip['engine_ms']:.1f} vs {clip['torch_ms']:.1f} ms)",
                     ">= 2x", verdict(clip["speedup"] >= 2)))
    if engine_fps and ramp:
        eff = ramp["capacity_fps"] / engine_fps
        rows.append(("service capacity / engine-alone capacity",
                     f"{100 * eff:.1f}% ({ramp['capacity_fps']:.0f} vs {engine_fps:.0f} frames/s, "
                     f"p99 <= {ramp['p99_target_ms']} ms, no drops)", ">= 85%", verdict(eff >= 0.85)))
    if half and dds:
        h = half["steps"][0]
        nc = h["latency"]["non_compute"]["p99_ms"]
        overhead = nc - dds["rtt_p50_ms"]
        rows.append(("service overhead p99 at half capacity (end-to-end - step - DDS round trip p50)",
                     f"{overhead:.3f} ms ({nc:.3f} - {dds['rtt_p50_ms']:.3f} ms, at {h['offered_fps']:.0f} "
                     "frames/s)", "<= 1 ms", verdict(overhead <= 1.0)))
    if fleet and single:
        f = fleet["steps"][0]
        step = single["steps"][0]["latency"]["step"]["p50_ms"]
        p99 = f["latency"]["end_to_end"]["p99_ms"]
        rows.append((f"{f['streams']} streams x {f['rate_hz']:.0f} Hz: p99 end-to-end / single-frame step",
                     f"{p99 / step:.2f}x ({p99:.2f} / {step:.3f} ms), lost {f['lost']}, "
                     f"dropped {f['dropped_queue_full']}", "<= 3x, lost 0",
                     verdict(p99 <= 3 * step and f["lost"] == 0)))
    if cap and "long_stream" in cap:
        ls = cap["long_stream"]
        dt = 100 * (ls["step_ms_at_end"] / ls["step_ms_at_150"] - 1)
        drss = ls["rss_mib_at_end"] - ls["rss_mib_at_150"]
        rows.append((f"one stream, frame 150 -> {ls['frames']}: step time, RSS",
                     f"{dt:+.1f}% ({ls['step_ms_at_150']:.3f} -> {ls['step_ms_at_end']:.3f} ms), "
                     f"{drss:+.2f} MiB", "flat", verdict(abs(dt) <= 10 and abs(drss) <= 1)))
    print("| ratio | measured | target | |\n|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    inputs = [(name, load(out, f)) for name, f in (
        ("1024 points, native (half capacity)", "half.json"),
        ("1024 points, PointCloud2 (half capacity)", "pc2_half.json"),
        ("LiDAR 50k-130k points, native, 4 x 10 Hz", "lidar.json"),
        ("LiDAR 50k-130k points, PointCloud2, 4 x 10 Hz", "lidar_pc2.json"))]
    inputs = [(n, r["steps"][0]) for n, r in inputs if r]
    if inputs:
        print("\n| input | frames/s | e2e p50 ms | e2e p99 ms | decode p50 ms | transport in p50 ms "
              "| step p50 ms | sent | labelled | dropped | lost |\n"
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for n, st in inputs:
            lat = st["latency"]
            print(f"| {n} | {st['offered_fps']:.0f} | {lat['end_to_end']['p50_ms']:.3f} | "
                  f"{lat['end_to_end']['p99_ms']:.3f} | {lat['decode']['p50_ms']:.3f} | "
                  f"{lat['transport_in']['p50_ms']:.3f} | {lat['step']['p50_ms']:.3f} | "
                  f"{st['sent']} | {st['labelled']} | {st['dropped_queue_full']} | {st['lost']} |")
    # Where the CPU goes at half capacity: per labelled frame, the service
    # process (engine step included) and the load generator (its frames and
    # the labels it reads), against the engine step alone.
    sc, lc = (os.path.join(out, f) for f in ("half_serve_cpu.txt", "half_loadgen_cpu.txt"))
    if half and single and os.path.exists(sc) and os.path.exists(lc):
        h = half["steps"][0]
        a, b = (float(v) for v in open(sc).read().split())
        u, k = (float(v) for v in open(lc).read().split()[-2:])
        n = max(1, h["labelled"])
        step = h["latency"]["step"]["p50_ms"]  # this phase's own step (warm caches)
        serve_ms, lg_ms = 1e3 * (b - a) / n, 1e3 * (u + k) / n
        print(f"\nCPU per labelled frame at half capacity ({n} frames): pn4d-serve "
              f"{serve_ms:.3f} ms (engine step p50 {step:.3f} ms, so {serve_ms - step:.3f} ms "
              f"for DDS, decode, queues and publish); pn4d loadgen {lg_ms:.3f} ms (its start-up, frames "
              "and the labels it reads, on the same two cores).")
    lidar_dds = load(out, "dds_rtt_lidar.json")
    if lidar_dds and dds:
        print(f"\nRaw DDS round trip p50: {dds['rtt_p50_ms']:.3f} ms at 1024 points, "
              f"{lidar_dds['rtt_p50_ms']:.3f} ms at {lidar_dds.get('points', 124000)} points.")


if __name__ == "__main__":
    main()
