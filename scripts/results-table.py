#!/usr/bin/env python3
"""docs/results.md's tables from the runs scripts/results-table.sh made.

Reads runs/table/<row>.log (the trainer's output: parameters, and the
engine's metrics on the test split at export). With --latency BUILD_DIR it
also times each exported model with `pn4d-train eval --latency` (engine,
one thread) and keeps the figure in runs/table/<row>.latency.txt.
Prints markdown; a row that has not run is marked so, never filled in.
Usage: scripts/results-table.py [--latency BUILD_DIR] [--runs runs/table]"""
import argparse
import os
import re
import subprocess
import sys

TABLE1 = [
    ("PointNet++ alone", "pointnet2"),
    ("T-only causal (P4Transformer-style), TTTT", "tttt_online"),
    ("M-only (P4Mamba-style), MMMM", "mmmm_online"),
    ("PointNet4D MTMT, online", "mtmt_online"),
    ("PointNet4D MTMT, offline", "mtmt_offline"),
    ("4DMAP (mask 50%) + fine-tune, online", "finetune_mask50_online"),
    ("4DMAP (mask 50%) + fine-tune, offline", "finetune_mask50_offline"),
]
LAYERS = [(f"{o}, online", f"{o.lower()}_online") for o in ("TTMM", "MMTT", "TMTM", "MTMT")]
MASK = [(f"4DMAP mask {r}% + fine-tune, online", f"finetune_mask{r}_online") for r in (25, 50, 75, 90)]
MASK.insert(0, ("scratch (no pretraining), online", "mtmt_online"))
LABELS = [("scratch, 10% of the labels", "labels10_scratch_online"),
          ("4DMAP (mask 50%) + fine-tune, 10% of the labels", "labels10_finetune_online"),
          ("scratch, all labels", "mtmt_online"),
          ("4DMAP (mask 50%) + fine-tune, all labels", "finetune_mask50_online")]


def parse(runs, row):
    path = os.path.join(runs, row + ".log")
    if not os.path.exists(path) or not os.path.exists(os.path.join(runs, row, "model.pn4d")):
        return None
    text = open(path).read()
    out = {}
    m = re.search(r"(\d+) parameters", text)
    out["params"] = int(m.group(1)) if m else None
    for key, name in (("acc", "frame accuracy"), ("edit", "edit"), ("f10", "F1@10"),
                      ("f25", "F1@25"), ("f50", "F1@50")):
        m = re.search(r"\| " + re.escape(name) + r" \| ([0-9.]+) \|", text)
        out[key] = float(m.group(1)) if m else None
    m = re.search(r"best val_acc ([0-9.]+) at epoch (\d+)", text)
    out["val"] = (float(m.group(1)), int(m.group(2))) if m else None
    m = re.search(r"([0-9.]+) s wall", text)
    out["wall_s"] = float(m.group(1)) if m else None
    lat = os.path.join(runs, row + ".latency.txt")
    if os.path.exists(lat):
        m = re.search(r"\(([^,]+), 1 thread\(s\), \d+ frames\): median ([0-9.]+) ms", open(lat).read())
        out["latency"] = f"{float(m.group(2)):.3f} ms ({m.group(1)})" if m else None
    return out


def time_model(build, runs, row):
    lat = os.path.join(runs, row + ".latency.txt")
    model = os.path.join(runs, row, "model.pn4d")
    if os.path.exists(lat) or not os.path.exists(model):
        return
    cfg = os.path.join("config/train/table", row + ".textproto")
    res = subprocess.run([os.path.join(build, "bin/pn4d-train"), "eval", "--model", model,
                          "--config", cfg, "--split", "test", "--latency", "--threads", "1"],
                         capture_output=True, text=True)
    if res.returncode != 0:
        sys.exit(f"results-table.py: eval of {model} failed:\n{res.stderr}")
    open(lat, "w").write(res.stdout)


def table(title, rows, runs):
    print(f"\n### {title}\n")
    print("| model | config | Acc | Edit | F1@10 | F1@25 | F1@50 | params | engine latency / frame "
          "| best val (epoch) | train wall |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---|---|---:|")
    for name, row in rows:
        r = parse(runs, row)
        cfg = f"`table/{row}`"
        if r is None:
            print(f"| {name} | {cfg} | not run | | | | | | | | |")
            continue
        f = lambda v: "" if v is None else f"{v:.2f}"
        val = f"{r['val'][0]:.2f} ({r['val'][1]})" if r["val"] else ""
        wall = f"{r['wall_s'] / 60:.1f} min" if r["wall_s"] else ""
        params = f"{r['params']:,}" if r["params"] else ""
        print(f"| {name} | {cfg} | {f(r['acc'])} | {f(r['edit'])} | {f(r['f10'])} | {f(r['f25'])} | "
              f"{f(r['f50'])} | {params} | {r.get('latency') or ''} | {val} | {wall} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--latency", metavar="BUILD_DIR")
    ap.add_argument("--runs", default="runs/table")
    a = ap.parse_args()
    if a.latency:
        for _, row in TABLE1 + LAYERS + MASK + LABELS:
            time_model(a.latency, a.runs, row)
    table("Table 1: action segmentation, Synth4D test split", TABLE1, a.runs)
    table("Layer order (online)", LAYERS, a.runs)
    table("4DMAP mask ratio (fine-tuned online)", MASK, a.runs)
    table("4DMAP with 10% of the labels (online)", LABELS, a.runs)


if __name__ == "__main__":
    main()
