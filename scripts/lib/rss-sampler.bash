# sample_rss PID FILE (sourced by scripts/soak.sh and scripts/churn.sh):
# in the background, once a second while PID lives, a line "SECONDS RSS_KIB"
# (seconds since the call, one decimal; VmRSS) appended to FILE. The
# sampler's pid is $! after the call.
sample_rss() {
  local pid="$1" file="$2"
  (
    t0=$(date +%s%N)
    while [ -r "/proc/$pid/status" ]; do
      rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
      ms=$((($(date +%s%N) - t0) / 1000000))
      [ -n "$rss" ] && echo "$((ms / 1000)).$((ms % 1000 / 100)) $rss"
      sleep 1
    done
  ) >"$file" &
}
