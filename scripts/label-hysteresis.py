#!/usr/bin/env python3
"""What a causal label filter would buy an online model (docs/results.md,
"A label filter instead of a steadier model" and "The published label").

Reads `pn4d infer --mode online --json` outputs (every frame's predicted and
true label) and replays the predictions through causal filters:
  - k frames in a row (--k): the published label switches to a new class
    only once that class has been predicted k frames in a row (k = 1 is the
    raw model);
  - a probability margin (--margins, needs `--json-probs` and
    `--label-margin 0` on the infer run): the label switches to the arg max
    only when its probability beats the current label's by the margin (the
    engine's label hysteresis, docs/design/engine.md);
  - an exponential moving average of the probabilities (--ema, needs
    `--json-probs`): the label is the arg max of a*before + (1-a)*now.
Prints frame accuracy and Edit (the segmental edit score, as `pn4d infer`
computes it) for each filter and file.

Usage: scripts/label-hysteresis.py T64.json [T96.json ...] [--k 1 2 3 4]
           [--margins 0.1 0.2 0.3] [--ema 0.3 0.5]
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


def argmax(p):
    return max(range(len(p)), key=lambda c: p[c])


def margin_filter(probs, m):
    out, cur = [], None
    for p in probs:
        top = argmax(p)
        if cur is None or (top != cur and p[top] - p[cur] >= m):
            cur = top
        out.append(cur)
    return out


def ema_filter(probs, a):
    out, s = [], None
    for p in probs:
        s = list(p) if s is None else [a * x + (1 - a) * y for x, y in zip(s, p)]
        out.append(argmax(s))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", nargs="+", help="outputs of pn4d infer --mode online --json")
    ap.add_argument("--k", type=int, nargs="*", default=[1, 2, 3, 4], help="filter lengths")
    ap.add_argument("--margins", type=float, nargs="*", default=[],
                    help="probability margins (needs --json-probs output)")
    ap.add_argument("--ema", type=float, nargs="*", default=[],
                    help="moving-average weights of the past (needs --json-probs output)")
    args = ap.parse_args()
    filters = [("k=%d" % k, "labels", (lambda e, k=k: hysteresis(e["labels"], k) if k > 1
                                       else e["labels"])) for k in args.k]
    filters += [("margin %g" % m, "probs", lambda e, m=m: margin_filter(e["probs"], m))
                for m in args.margins]
    filters += [("ema %g" % a, "probs", lambda e, a=a: ema_filter(e["probs"], a))
                for a in args.ema]
    runs = []
    for path in args.json:
        try:
            with open(path) as f:
                run = json.load(f)
            episodes = run["episodes"]
            for e in episodes:
                e["truth"]
        except (OSError, ValueError, KeyError) as e:
            sys.exit(f"label-hysteresis: cannot read '{path}': {e}; expected pn4d infer --json "
                     "output on a labelled split")
        if any(need == "probs" for _, need, _ in filters) and not all("probs" in e
                                                                      for e in episodes):
            sys.exit(f"label-hysteresis: '{path}' has no probabilities; --margins and --ema need "
                     "pn4d infer --json --json-probs --label-margin 0")
        runs.append((path, episodes))
    print("| filter | " + " | ".join("%s acc / Edit" % p for p, _ in runs) + " |")
    print("|---|" + "---:|" * len(runs))
    for name, _, f in filters:
        cells = []
        for _, episodes in runs:
            right = total = 0
            edits = []
            for e in episodes:
                pred = f(e)
                truth = e["truth"]
                right += sum(p == t for p, t in zip(pred, truth))
                total += len(truth)
                edits.append(edit_score(pred, truth))
            cells.append("%.1f / %.1f" % (100.0 * right / total, sum(edits) / len(edits)))
        print("| %s | %s |" % (name, " | ".join(cells)))


if __name__ == "__main__":
    main()
