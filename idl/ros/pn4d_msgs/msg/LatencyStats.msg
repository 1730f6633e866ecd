# Percentiles of one latency over a telemetry window, in microseconds.
uint32 samples
float32 p50_us
float32 p90_us
float32 p99_us
float32 max_us
