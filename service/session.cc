#include "service/session.h"

namespace pn4d::service {

Session::Session(std::string stream_id, OnlineSession engine_state, const SessionOptions& opt)
    : ring(opt.ring_capacity),
      worker(std::move(engine_state)),
      stream_id_(std::move(stream_id)),
      options_(opt) {}

void Session::Retain(SharedFrame frame) {
  if (options_.history_frames <= 0) return;
  const size_t bytes = frame->Bytes();
  if (bytes > options_.history_max_bytes) return;
  worker.history.push_back(std::move(frame));
  worker.history_bytes += bytes;
  while (worker.history.size() > static_cast<size_t>(options_.history_frames) ||
         worker.history_bytes > options_.history_max_bytes) {
    worker.history_bytes -= worker.history.front()->Bytes();
    worker.history.pop_front();
  }
}

HistorySlice Session::History(uint64_t first_seq, uint64_t last_seq) const {
  HistorySlice slice;
  if (first_seq > last_seq) {
    slice.status = Status::InvalidArgument("history range first_seq " + std::to_string(first_seq) +
                                           " > last_seq " + std::to_string(last_seq));
    return slice;
  }
  for (size_t i = 0; i < worker.history.size(); ++i) {
    const SharedFrame& f = worker.history[i];
    if (f->seq >= first_seq && f->seq <= last_seq) slice.frames.push_back(f);
  }
  if (slice.frames.empty()) {
    std::string held = "nothing";
    if (!worker.history.empty()) {
      held = "seq " + std::to_string(worker.history.front()->seq) + ".." +
             std::to_string(worker.history.back()->seq);
    }
    slice.status = Status::NotFound("stream '" + stream_id_ + "' retains no frame in seq " +
                                    std::to_string(first_seq) + ".." + std::to_string(last_seq) +
                                    " (it holds " + held + ")");
  } else if (slice.frames.front()->seq != first_seq || slice.frames.back()->seq != last_seq) {
    slice.status =
        Status::NotFound("stream '" + stream_id_ + "' retains only seq " +
                         std::to_string(slice.frames.front()->seq) + ".." +
                         std::to_string(slice.frames.back()->seq) + " of the requested " +
                         std::to_string(first_seq) + ".." + std::to_string(last_seq));
    slice.frames.clear();
  }
  return slice;
}

void Session::ClearHistory() {
  worker.history.clear();
  worker.history_bytes = 0;
}

uint64_t StreamSeed(const std::string& stream_id) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : stream_id) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace pn4d::service
