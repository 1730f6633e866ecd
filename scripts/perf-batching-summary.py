#!/usr/bin/env python3
"""Summary of scripts/perf-batching.sh: medians and ranges over the runs.

Usage: perf-batching-summary.py OUT_DIR [P99_TARGET_MS] [BASELINE]
Reads OUT_DIR/run*/batch<B>[bf16]_arena<A>[_qos<Q>]/{engine,engine_arena1,streams*,capacity}.json
and prints markdown: per configuration (pipeline.max_batch B, malloc arena
setting A), the stream-count ramp (p99, drops, lost per step, the knee),
the capacity, the engine alone and their ratio; then each configuration's
ratios to the baseline (BASELINE, batch1_arena1: today's service) of the same run,
with their median.
"""
import glob
import json
import os
import re
import statistics
import sys


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def med_range(values, fmt="{:.1f}"):
    values = [v for v in values if v is not None]
    if not values:
        return "n/a"
    m = statistics.median(values)
    return (fmt + " (" + fmt + "–" + fmt + ")").format(m, min(values), max(values))


def main():
    out = sys.argv[1]
    target = float(sys.argv[2]) if len(sys.argv) > 2 else 25.0
    runs = sorted(glob.glob(os.path.join(out, "run*")), key=lambda p: int(re.sub(r"\D", "", os.path.basename(p))))
    def config_key(name):
        m = re.match(r"batch(\d+)(bf16)?_arena([^_]+)(_qos\w+)?$", name)
        return ((int(m.group(1)), bool(m.group(2)), m.group(3) != "1", m.group(3), m.group(4) or "")
                if m else (0, True, True, name, ""))

    def one_arena(name):
        m = re.match(r"batch\d+(?:bf16)?_arena([^_]+)", name)
        return bool(m) and m.group(1) == "1"

    modes = sorted({os.path.basename(p) for r in runs for p in glob.glob(os.path.join(r, "batch*"))},
                   key=config_key)
    baseline = sys.argv[3] if len(sys.argv) > 3 else "batch1_arena1"
    data = {}  # (run, config) -> dict
    for r in runs:
        for b in modes:
            d = os.path.join(r, b)
            eng = load(os.path.join(d, "engine.json"))
            eng1 = load(os.path.join(d, "engine_arena1.json"))
            cap = load(os.path.join(d, "capacity.json"))
            streams = {}
            for p in glob.glob(os.path.join(d, "streams*.json")):
                j = load(p)
                if j and j.get("steps"):
                    s = j["steps"][0]
                    streams[s["streams"]] = s
            cpu = load(os.path.join(d, "cpu.json"))
            eng_cpu = load(os.path.join(d, "engine_cpu.json"))
            serve_cpu = None
            try:
                with open(os.path.join(d, "serve_cpu.txt")) as f:
                    c0, c1 = map(float, f.read().split())
                labelled = cpu["steps"][0]["labelled"] if cpu and cpu.get("steps") else 0
                if labelled:
                    serve_cpu = 1e3 * (c1 - c0) / labelled
            except (OSError, ValueError):
                pass
            data[(r, b)] = {
                "serve_cpu_ms": serve_cpu,
                "engine_cpu_ms": eng_cpu.get("cpu_ms_per_frame") if eng_cpu else None,
                "engine": eng["frames_per_s"] if eng else None,
                "engine_arena1": eng1["frames_per_s"] if eng1 else None,
                "capacity": cap["capacity_fps"] if cap else None,
                "streams": streams,
            }
    print("# Batched vs unbatched service (%s)\n" % out)
    print("%d run(s); median (min–max) over the runs. p99 target %.0f ms.\n" % (len(runs), target))
    for b in modes:
        print("## %s%s\n" % (b, " (baseline: today's service)" if b == baseline else ""))
        counts = sorted({m for r in runs for m in data[(r, b)]["streams"]})
        print("| streams x 10 Hz | p50 ms | p99 ms | dropped | lost |")
        print("|---:|---:|---:|---:|---:|")
        knees = []
        for m in counts:
            steps = [data[(r, b)]["streams"].get(m) for r in runs]
            steps = [s for s in steps if s]
            p50 = [s["latency"]["end_to_end"]["p50_ms"] for s in steps]
            p99 = [s["latency"]["end_to_end"]["p99_ms"] for s in steps]
            drops = [s["dropped_queue_full"] + s["dropped_duplicate"] + s["dropped_shutdown"] +
                     sum(s["refused"].values()) for s in steps]
            lost = [s["lost"] for s in steps]
            print("| %d | %s | %s | %s | %s |" % (m, med_range(p50, "{:.2f}"), med_range(p99, "{:.2f}"),
                                                 med_range(drops, "{:.0f}"), med_range(lost, "{:.0f}")))
        for r in runs:
            knee = 0
            for m in counts:
                s = data[(r, b)]["streams"].get(m)
                if not s:
                    continue
                dropped = s["dropped_queue_full"] + s["dropped_duplicate"] + s["dropped_shutdown"] + \
                    sum(s["refused"].values())
                if s["latency"]["end_to_end"]["p99_ms"] <= target and dropped == 0 and s["lost"] == 0:
                    knee = m
                else:
                    break
            knees.append(knee)
        top = max(counts) if counts else None
        sat = [data[(r, b)]["streams"][top]["labelled_fps"] for r in runs
               if top in data[(r, b)]["streams"]]
        print("\nsaturated throughput (labelled frames/s at %s streams x 10 Hz, overloaded): %s" %
              (top, med_range(sat)))
        caps = [data[(r, b)]["capacity"] for r in runs]
        engs = [data[(r, b)]["engine"] for r in runs]
        engs1 = [data[(r, b)]["engine_arena1"] for r in runs]
        same = engs1 if one_arena(b) else engs  # the engine with the service's arenas
        eff = [100.0 * c / e for c, e in zip(caps, same) if c and e]
        arena = [a / e for a, e in zip(engs1, engs) if a and e]
        print("\nknee (most streams at 10 Hz passing, per run): %s" % ", ".join(map(str, knees)))
        print("\ncapacity at 64 streams (frames/s, p99 <= %.0f ms, no drop, no loss): %s" %
              (target, med_range(caps)))
        print("engine alone, 64 sessions, same batch, default arenas (frames/s): %s" % med_range(engs))
        print("engine alone, one malloc arena (MALLOC_ARENA_MAX=1): %s; / default arenas, same run: %s" %
              (med_range(engs1), med_range(arena, "{:.2f}x")))
        print("service / engine alone with the same arenas: %s %%" % med_range(eff))
        scpu = [data[(r, b)]["serve_cpu_ms"] for r in runs]
        ecpu = [data[(r, b)]["engine_cpu_ms"] for r in runs]
        ceff = [100.0 * e / c for c, e in zip(scpu, ecpu) if c and e]
        print("CPU per labelled frame: pn4d-serve %s ms, engine alone %s ms; engine / service: %s %%\n" %
              (med_range(scpu, "{:.3f}"), med_range(ecpu, "{:.3f}"), med_range(ceff)))
    if baseline in modes:
        for b in [m for m in modes if m != baseline]:
            print("## Same-run ratios, %s / %s\n" % (b, baseline))
            print("| run | service capacity | saturated throughput | engine alone | 64 x 10 Hz p99 |"
                  " service CPU/frame, baseline / this |")
            print("|---|---:|---:|---:|---:|---:|")
            cr, er, pr, tr, ur = [], [], [], [], []
            for r in runs:
                a, u = data[(r, b)], data[(r, baseline)]
                c = a["capacity"] / u["capacity"] if a["capacity"] and u["capacity"] else None
                e = a["engine"] / u["engine"] if a["engine"] and u["engine"] else None
                sa, su = a["streams"].get(64), u["streams"].get(64)
                p = (sa["latency"]["end_to_end"]["p99_ms"] / su["latency"]["end_to_end"]["p99_ms"]
                     if sa and su and su["latency"]["end_to_end"]["p99_ms"] > 0 else None)
                top = max(a["streams"]) if a["streams"] else None
                ta, tu = a["streams"].get(top), u["streams"].get(top)
                t = ta["labelled_fps"] / tu["labelled_fps"] if ta and tu and tu["labelled_fps"] else None
                cu = (u["serve_cpu_ms"] / a["serve_cpu_ms"]
                      if a["serve_cpu_ms"] and u["serve_cpu_ms"] else None)
                cr.append(c)
                er.append(e)
                pr.append(p)
                tr.append(t)
                ur.append(cu)
                f = lambda v: "n/a" if v is None else "%.2fx" % v
                print("| %s | %s | %s | %s | %s | %s |" % (os.path.basename(r), f(c), f(t), f(e), f(p),
                                                            f(cu)))
            print("| median (range) | %s | %s | %s | %s | %s |\n" % (
                med_range(cr, "{:.2f}x"), med_range(tr, "{:.2f}x"), med_range(er, "{:.2f}x"),
                med_range(pr, "{:.2f}x"), med_range(ur, "{:.2f}x")))

if __name__ == "__main__":
    main()
