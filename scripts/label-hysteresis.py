#!/usr/bin/env python3
"""What a causal label filter would buy an online model (docs/results.md,
"A label filter instead of a steadier model").

Reads `pn4d infer --mode online --json` outputs (every frame's predicted and
true label) and replays the predictions through a hysteresis filter: the
published label switches to a new class only once that class has been
predicted k frames in a row (k = 1 is the raw model). Prints frame accuracy
and Edit (the segmental edit score, as `pn4d infer` computes it) for each k.

Usage: scripts/label-hysteresis.py T64.json [T96.json ...] [--k 1 2 3 4]
"""
import argparse
import json
import sys


def segments(seq):
    out = []
    for x in seq:
        if not out or out[-1] != x:
            out.append(x)
    return out


def levenshtein(a, b):
    prev = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        cur = [i]
        for j, y in enumerate(b, 1):
            cur.append(min(prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (x != y)))
        prev = cur
    return prev[-1]


def edit_score(pred, truth):
    a, b = segments(pred), segments(truth)
    return (1 - levenshtein(a, b) / max(len(a), len(b))) * 100


def hysteresis(labels, k):
    out, cur, cand, n = [], None, None, 0
    for x in labels:
        if cur is None:
            cur = x
        if x == cur:
            cand, n = None, 0
        else:
            if x == cand:
                n += 1
            else:
                cand, n = x, 1
            if n >= k:
                cur, cand, n = x, None, 0
        out.append(cur)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", nargs="+", help="outputs of pn4d infer --mode online --json")
    ap.add_argument("--k", type=int, nargs="+", default=[1, 2, 3, 4], help="filter lengths")
    args = ap.parse_args()
    print("| file | " + " | ".join("k=%d acc / Edit" % k for k in args.k) + " |")
    print("|---|" + "---:|" * len(args.k))
    for path in args.json:
        try:
            with open(path) as f:
                run = json.load(f)
            episodes = run["episodes"]
        except (OSError, ValueError, KeyError) as e:
            sys.exit(f"label-hysteresis: cannot read '{path}': {e}; expected pn4d infer --json output")
        cells = []
        for k in args.k:
            right = total = 0
            edits = []
            for e in episodes:
                pred = hysteresis(e["labels"], k) if k > 1 else e["labels"]
                truth = e["truth"]
                right += sum(p == t for p, t in zip(pred, truth))
                total += len(truth)
                edits.append(edit_score(pred, truth))
            cells.append("%.1f / %.1f" % (100.0 * right / total, sum(edits) / len(edits)))
        print("| %s | %s |" % (path, " | ".join(cells)))


if __name__ == "__main__":
    main()
