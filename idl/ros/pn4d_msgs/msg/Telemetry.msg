# Periodic service report (reliable, transient local, keep last 1).
string service_id
int64 stamp_ns
uint64 report_index
bool final_report
uint32 sessions_active
uint64 sessions_evicted
uint32 run_queue_depth
uint32 workers
uint32 batch_queue_depth
uint64 batch_requests
uint64 dds_samples_lost
uint64 dds_samples_rejected
StreamTelemetry total
StreamTelemetry[] streams
