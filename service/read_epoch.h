// Epoch-based reclamation for read-mostly data published through an atomic
// pointer (docs/design/admission.md). Readers mark the span in which they may
// hold such a pointer with an EpochReadSection; a writer that unlinks an
// object takes a tag with EpochRetireTag and frees the object once
// EpochPassed(tag) says that every reader that could have seen it has left.
//
// Readers never wait and never write anything but their own thread's slot:
// entering a section is one load of the global epoch and one store to a
// per-thread slot; leaving is one store. Writers never wait either: they
// retire and free later, or (shutdown only) call EpochWaitPassed.
//
// Thread-safety: every function may be called from any thread. Sections
// nest. One process-wide domain: a slot is claimed by a thread on its first
// section and given back when the thread exits.
#pragma once

#include <cstdint>

namespace pn4d::service {

class EpochReadSection {
 public:
  EpochReadSection();
  ~EpochReadSection();
  EpochReadSection(const EpochReadSection&) = delete;
  EpochReadSection& operator=(const EpochReadSection&) = delete;
};

// Advances the epoch. Call after unlinking an object (after the store that
// makes it unreachable); the object may be freed when EpochPassed(tag).
uint64_t EpochRetireTag();

// True when no thread is still inside a section it entered before the call
// to EpochRetireTag that returned `tag`.
bool EpochPassed(uint64_t tag);

// Waits (yielding) until EpochPassed(tag). Must not be called inside a
// section: it would wait for itself.
void EpochWaitPassed(uint64_t tag);

}  // namespace pn4d::service
