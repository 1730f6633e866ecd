// RAII ownership of HDF5 identifiers, and the one lock that every HDF5 call
// of this module takes. Debian 12's libhdf5 is built thread-safe (it
// serialises its API behind a global lock of its own), but builds without
// that option exist and are not safe at all; one lock here keeps the reader's
// thread-safety promise on either, at no cost in parallelism, since HDF5
// never ran two calls at once anyway. Internal to datasets/.
#pragma once

#include <hdf5.h>

#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "common/status.h"

namespace pn4d::datasets {

// Locks HDF5 for the caller's scope; also silences HDF5's own error printing
// (errors are reported as Status values instead).
std::unique_lock<std::recursive_mutex> LockHdf5();

class H5Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  H5Handle() = default;
  H5Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  H5Handle(const H5Handle&) = delete;
  H5Handle& operator=(const H5Handle&) = delete;
  H5Handle(H5Handle&& o) noexcept : id_(std::exchange(o.id_, -1)), closer_(o.closer_) {}
  H5Handle& operator=(H5Handle&& o) noexcept {
    if (this != &o) {
      Reset();
      id_ = std::exchange(o.id_, -1);
      closer_ = o.closer_;
    }
    return *this;
  }
  ~H5Handle() { Reset(); }

  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  void Reset() {
    if (id_ >= 0 && closer_ != nullptr) closer_(id_);
    id_ = -1;
  }

 private:
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

// Writes a 1-D array of variable-length UTF-8 strings as attribute `name` of
// `object` (h5py reads it as a list of str).
Status WriteStringListAttribute(hid_t object, const char* name,
                                const std::vector<std::string>& values);
// Reads such an attribute; *present = false (and Ok) when it does not exist.
// A list over kMaxStringListEntries is refused before it is read: the count
// comes from the file, and sizes both the buffer and libhdf5's reads. (It
// does not stop libhdf5's own hang on a corrupt global heap,
// docs/design/hostile-input.md.)
inline constexpr uint64_t kMaxStringListEntries = 1024;
Status ReadStringListAttribute(hid_t object, const char* name, std::vector<std::string>* values,
                               bool* present);

}  // namespace pn4d::datasets
