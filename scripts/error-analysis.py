#!/usr/bin/env python3
"""Where an action-segmentation model's frame errors are.

Reads the JSON of `pn4d infer --json` (which holds every frame's predicted and
true label) and prints, as markdown:
  - each class's frames, accuracy and the class it is most often taken for;
  - the errors by frames since the last true segment boundary: an online
    (causal) model cannot see that an action changed until its motion shows,
    so its errors gather in the first frames of each segment;
  - what one to three frames of lag at every boundary would cost: the
    accuracy of the true labels themselves, delayed by d frames (a causal
    labeller right everywhere but d frames late at each change), and the
    accuracy the model would have if it were right on every frame from the
    third of each segment on (its errors on the first two kept);
  - the most frequent (truth -> predicted) confusions.

Usage: pn4d infer --data split.h5 --json > out.json
       scripts/error-analysis.py out.json [--top 10]
"""
import argparse
import collections
import json
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", help="output of pn4d infer --json")
    ap.add_argument("--top", type=int, default=10, help="confusions to list")
    args = ap.parse_args()
    try:
        with open(args.json) as f:
            run = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        sys.exit(f"error-analysis: cannot read '{args.json}': {e}; expected pn4d infer --json output")
    episodes = [e for e in run.get("episodes", []) if "truth" in e]
    if not episodes:
        sys.exit(f"error-analysis: '{args.json}' has no episode with true labels; "
                 "expected pn4d infer --json on a labelled split")
    names = run.get("classes") or []

    def name(c):
        return names[c] if 0 <= c < len(names) else str(c)

    frames = collections.Counter()
    correct = collections.Counter()
    confusion = collections.Counter()
    since_total = collections.Counter()
    since_errors = collections.Counter()
    buckets = [(0, 0), (1, 1), (2, 2), (3, 3), (4, 7), (8, 15), (16, None)]

    def bucket(d):
        for lo, hi in buckets:
            if d >= lo and (hi is None or d <= hi):
                return (lo, hi)

    total = errors = 0
    for e in episodes:
        last = 0
        for i, (p, t) in enumerate(zip(e["labels"], e["truth"])):
            if i > 0 and t != e["truth"][i - 1]:
                last = i
            b = bucket(i - last)
            since_total[b] += 1
            frames[t] += 1
            total += 1
            if p == t:
                correct[t] += 1
            else:
                errors += 1
                confusion[(t, p)] += 1
                since_errors[b] += 1

    print(f"{run.get('model', '?')} ({run.get('mode', '?')}): {len(episodes)} episodes, "
          f"{total} frames, frame accuracy {100.0 * (total - errors) / total:.2f}%, {errors} errors\n")
    print("| class | frames | accuracy | most often taken for |")
    print("|---|---|---|---|")
    for c in sorted(frames):
        taken = [(n, p) for (t, p), n in confusion.items() if t == c]
        worst = max(taken) if taken else None
        worst_text = f"{name(worst[1])} ({worst[0]})" if worst else "-"
        print(f"| {name(c)} | {frames[c]} | {100.0 * correct[c] / frames[c]:.1f} | {worst_text} |")
    print("\n| frames since the true boundary | frames | errors | error rate | share of errors |")
    print("|---|---|---|---|---|")
    for b in buckets:
        lo, hi = b
        label = str(lo) if lo == hi else (f"{lo}-{hi}" if hi is not None else f"{lo}+")
        n, k = since_total[b], since_errors[b]
        if n:
            print(f"| {label} | {n} | {k} | {100.0 * k / n:.1f}% | {100.0 * k / max(1, errors):.1f}% |")
    lags = [1, 2, 3]
    delayed_right = collections.Counter()
    for e in episodes:
        truth = e["truth"]
        for d in lags:
            delayed_right[d] += sum(truth[max(0, i - d)] == t for i, t in enumerate(truth))
    first = since_total[(0, 0)] + since_total[(1, 1)]
    first_errors = since_errors[(0, 0)] + since_errors[(1, 1)]
    print("\n| what lag at the boundaries costs | frame accuracy |")
    print("|---|---|")
    for d in lags:
        print(f"| the true labels, {d} frame(s) late at every change | "
              f"{100.0 * delayed_right[d] / total:.1f}% |")
    print(f"| this model, right on every frame from the third of each segment on "
          f"(its errors on the first two kept; those are {100.0 * first / total:.1f}% of the frames) | "
          f"{100.0 * (total - first_errors) / total:.1f}% |")
    print(f"| this model on the first two frames of each segment | "
          f"{100.0 * (first - first_errors) / max(1, first):.1f}% |")
    print(f"| this model on the rest | "
          f"{100.0 * (total - first - errors + first_errors) / max(1, total - first):.1f}% |")
    print("\n| truth | predicted | frames |")
    print("|---|---|---|")
    for (t, p), n in confusion.most_common(args.top):
        print(f"| {name(t)} | {name(p)} | {n} |")


if __name__ == "__main__":
    main()
