#!/usr/bin/env bash
# scripts/check-layout.sh passes on this tree and fails, naming the line,
# on a tree where clients/ includes service/ or datasets/ includes engine/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
check="$root/scripts/check-layout.sh"
"$check" "$root"

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
expect_failure() {  # folder file include
  rm -rf "$tmp/t" && mkdir -p "$tmp/t/$1" && cd "$tmp/t" && git init -q .
  printf '#include "%s"\n' "$3" >"$1/$2"
  git add -A
  if out=$("$check" "$tmp/t" 2>&1); then
    echo "FAIL: check-layout accepted $1/$2 including $3"; exit 1
  fi
  grep -q "$1/$2:1:" <<<"$out" || { echo "FAIL: no line named in: $out"; exit 1; }
}
expect_failure clients client.cc service/pipeline.h
expect_failure datasets episode.h engine/model.h
expect_failure common status.h engine/model.h
expect_failure engine model.cc pn4d_labels.h
echo "layout check: accepts this tree, rejects four violations"
