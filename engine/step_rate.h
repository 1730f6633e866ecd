// Rate-aware stepping: which frames of a stream a model trained at R Hz
// steps on, read from the frames' source stamps, so that a faster sensor
// feeds the model at about R Hz. A frame is stepped when its stamp reaches
// the next step time (less an eighth of a period, for stamp jitter); the
// step times advance by whole periods, keeping phase, and restart from the
// frame after a pause longer than a period. A slower stream steps every
// frame: nothing is made up between its frames.
//
// A stream's first frame, a frame after Reset, a frame without a stamp
// (<= 0) and a frame whose stamp goes back all step, and the last two
// restart the phase. A plain value owned by the one thread that steps the
// stream's session; not synchronised.
#pragma once

#include <cstdint>

namespace pn4d {

class StepRateGate {
 public:
  // The step period of a model trained at `rate_hz`; 0 (every frame steps)
  // for a rate <= 0.
  static int64_t PeriodNs(double rate_hz);

  // Whether the frame stamped `stamp_ns` steps the model, for steps every
  // `period_ns` (<= 0: every frame steps). A stream keeps one period.
  bool Admit(int64_t stamp_ns, int64_t period_ns);
  // The next frame steps (a session reset).
  void Reset() { primed_ = false; }

  // The gate's whole state, so that a stream that moves to another replica
  // keeps its phase (service/pipeline.cc, StreamState).
  struct State {
    bool primed = false;
    int64_t next_ns = 0;
    int64_t last_stamp_ns = 0;
  };
  State state() const { return {primed_, next_ns_, last_stamp_ns_}; }
  void Restore(const State& s) {
    primed_ = s.primed;
    next_ns_ = s.next_ns;
    last_stamp_ns_ = s.last_stamp_ns;
  }

 private:
  bool primed_ = false;
  int64_t next_ns_ = 0;
  int64_t last_stamp_ns_ = 0;
};

}  // namespace pn4d
