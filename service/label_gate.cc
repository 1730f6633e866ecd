#include "service/label_gate.h"

#include <spdlog/spdlog.h>

#include "common/clock.h"

namespace pn4d::service {
namespace {

bool IsFrameLabel(const msg::FrameLabels& label) {
  switch (label.status()) {
    case msg::STATUS_END_OF_SESSION_IDLE:
    case msg::STATUS_END_OF_SESSION_SHUTDOWN:
    case msg::STATUS_END_OF_SESSION_MOVED:
      return false;
    default:
      return true;
  }
}

}  // namespace

LabelGate::LabelGate(const StreamOwnership* ownership, size_t retain_frames,
                     int64_t promote_after_ns, Write write)
    : ownership_(ownership),
      retain_frames_(retain_frames),
      promote_after_ns_(promote_after_ns),
      write_(std::move(write)) {}

void LabelGate::Observe(const msg::FrameLabels& label, int64_t now_ns) {
  if (label.served_by() == ownership_->self()) return;
  Observation o;
  o.stream_id = label.stream_id();
  o.served_by = label.served_by();
  o.seq = label.seq();
  o.frame_label = IsFrameLabel(label);
  o.moved = label.status() == msg::STATUS_END_OF_SESSION_MOVED;
  o.now_ns = now_ns;
  observed_.enqueue(std::move(o));
}

void LabelGate::DrainObservationsLocked() {
  Observation o;
  while (observed_.try_dequeue(o)) {
    auto it = entries_.find(o.stream_id);
    if (it == entries_.end()) continue;  // not a stream of this replica
    Entry& e = it->second;
    if (e.live) continue;  // another replica's stray label; this one is the primary
    e.last_publisher = o.served_by;
    e.last_other_ns = o.now_ns;
    if (o.frame_label) {
      e.has_delivered = true;
      e.last_delivered_seq = o.seq;
      e.moved_seen = false;
    }
    if (o.moved) e.moved_seen = true;
  }
}

LabelGate::Entry& LabelGate::EntryLocked(const msg::FrameLabels& label, int64_t now_ns) {
  auto [it, inserted] = entries_.try_emplace(label.stream_id());
  if (inserted) {
    // A stream's first label here: live if this replica is its primary.
    it->second.live = ownership_->RankNow(label.stream_id()) == 0;
    it->second.last_other_ns = now_ns;
  }
  return it->second;
}

bool LabelGate::WriteLocked(const msg::FrameLabels& label, Entry* e) {
  if (e->catching_up && IsFrameLabel(label)) {
    // OK labels only: a reset (a robot that restarted its sequence) starts
    // anew whatever its seq.
    if (label.status() == msg::STATUS_OK && label.seq() <= e->last_delivered_seq) return true;
    e->catching_up = false;
  }
  if (IsFrameLabel(label)) {
    e->has_delivered = true;
    e->last_delivered_seq = label.seq();
  }
  return write_(label);
}

bool LabelGate::Route(const msg::FrameLabels& label, int64_t now_ns) {
  std::lock_guard lock(mu_);
  DrainObservationsLocked();
  if (!IsFrameLabel(label)) {
    auto it = entries_.find(label.stream_id());
    const bool live =
        it != entries_.end() ? it->second.live : ownership_->RankNow(label.stream_id()) == 0;
    // A standby's session ends silently: the primary's goes on.
    const bool ok = live ? write_(label) : true;
    if (it != entries_.end()) entries_.erase(it);
    return ok;
  }
  Entry& e = EntryLocked(label, now_ns);
  if (!e.live) {
    e.retained.push_back(label);
    while (e.retained.size() > retain_frames_) e.retained.pop_front();
    if (!MayPromoteLocked(label.stream_id(), e, now_ns)) return true;
    return PromoteLocked(label.stream_id(), &e);
  }
  return WriteLocked(label, &e);
}

bool LabelGate::MayPromoteLocked(const std::string& stream_id, const Entry& e,
                                 int64_t now_ns) const {
  if (ownership_->RankNow(stream_id) != 0) return false;
  if (e.moved_seen) return true;  // the old primary ended it, with its last label before
  if (!e.last_publisher.empty() && !ownership_->Present(e.last_publisher)) return true;  // died
  return now_ns - e.last_other_ns > promote_after_ns_;
}

bool LabelGate::PromoteLocked(const std::string& stream_id, Entry* e) {
  // The labels no subscriber saw: those after the last one published. A
  // seq can go backwards (a reset), so look for that label from the end.
  size_t first = 0;
  if (e->has_delivered) {
    size_t i = e->retained.size();
    while (i > 0 && e->retained[i - 1].seq() != e->last_delivered_seq) --i;
    if (i > 0) {
      first = i;
    } else {
      while (first < e->retained.size() && e->retained[first].seq() <= e->last_delivered_seq) {
        ++first;
      }
    }
  }
  const size_t count = e->retained.size() - first;
  if (first < e->retained.size() && e->has_delivered &&
      e->retained[first].seq() > e->last_delivered_seq + 1) {
    // The standby's window did not reach back far enough.
    spdlog::warn(
        "fleet: stream '{}': labels of seq {}..{} were published by no replica (the standby "
        "retains {} labels)",
        stream_id, e->last_delivered_seq + 1, e->retained[first].seq() - 1, retain_frames_);
  }
  spdlog::info(
      "fleet: stream '{}' taken over as primary from '{}', {} labels recovered after seq {}",
      stream_id, e->last_publisher.empty() ? std::string("none") : e->last_publisher, count,
      e->has_delivered ? std::to_string(e->last_delivered_seq) : "none");
  bool ok = true;
  e->live = true;
  for (size_t i = first; i < e->retained.size(); ++i) ok &= WriteLocked(e->retained[i], e);
  // Its own labels may not have reached the last one published yet (a
  // worker behind the old primary's): those still to come are not sent.
  e->catching_up = e->has_delivered;
  e->retained.clear();
  e->moved_seen = false;
  e->last_publisher.clear();
  ++promotions_;
  recovered_ += count;
  return ok;
}

void LabelGate::Demote(const std::string& stream_id) {
  std::lock_guard lock(mu_);
  auto it = entries_.find(stream_id);
  if (it == entries_.end()) return;
  it->second.live = false;
  it->second.moved_seen = false;
  it->second.last_publisher.clear();
  it->second.last_other_ns = SteadyNs();
}

void LabelGate::Forget(const std::string& stream_id) {
  std::lock_guard lock(mu_);
  entries_.erase(stream_id);
}

void LabelGate::Tick(int64_t now_ns) {
  std::lock_guard lock(mu_);
  DrainObservationsLocked();
  for (auto& [id, e] : entries_) {
    if (!e.live && MayPromoteLocked(id, e, now_ns)) PromoteLocked(id, &e);
  }
}

uint64_t LabelGate::promotions() const {
  std::lock_guard lock(mu_);
  return promotions_;
}

uint64_t LabelGate::labels_recovered() const {
  std::lock_guard lock(mu_);
  return recovered_;
}

bool LabelGate::IsLive(const std::string& stream_id) const {
  std::lock_guard lock(mu_);
  auto it = entries_.find(stream_id);
  return it != entries_.end() && it->second.live;
}

}  // namespace pn4d::service
