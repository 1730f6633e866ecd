#include "datasets/hdf5_handle.h"

namespace pn4d::datasets {

std::unique_lock<std::recursive_mutex> LockHdf5() {
  static std::recursive_mutex mutex;
  std::unique_lock<std::recursive_mutex> lock(mutex);
  static const bool silenced = [] {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)silenced;
  return lock;
}

namespace {

H5Handle VariableStringType() {
  H5Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  return type;
}

}  // namespace

Status WriteStringListAttribute(hid_t object, const char* name,
                                const std::vector<std::string>& values) {
  auto lock = LockHdf5();
  std::vector<const char*> pointers;
  for (const std::string& v : values) pointers.push_back(v.c_str());
  const hsize_t dims[1] = {values.size()};
  H5Handle space(H5Screate_simple(1, dims, nullptr), H5Sclose);
  H5Handle type = VariableStringType();
  H5Handle attr(H5Acreate2(object, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                H5Aclose);
  if (!attr.valid() ||
      H5Awrite(attr.get(), type.get(), pointers.empty() ? nullptr : pointers.data()) < 0) {
    return Status::IoError(std::string("cannot write attribute '") + name + "'");
  }
  return Status::Ok();
}

Status ReadStringListAttribute(hid_t object, const char* name, std::vector<std::string>* values,
                               bool* present) {
  auto lock = LockHdf5();
  values->clear();
  *present = false;
  const htri_t exists = H5Aexists(object, name);
  if (exists < 0) return Status::Corrupt(std::string("cannot query attribute '") + name + "'");
  if (exists == 0) return Status::Ok();
  H5Handle attr(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
  if (!attr.valid()) return Status::Corrupt(std::string("cannot open attribute '") + name + "'");
  H5Handle file_type(H5Aget_type(attr.get()), H5Tclose);
  if (H5Tget_class(file_type.get()) != H5T_STRING) {
    return Status::InvalidArgument(std::string("attribute '") + name +
                                   "' is not a list of strings");
  }
  H5Handle space(H5Aget_space(attr.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  hsize_t count = 1;
  if (rank == 1) {
    H5Sget_simple_extent_dims(space.get(), &count, nullptr);
  } else if (rank != 0) {
    return Status::InvalidArgument(std::string("attribute '") + name + "' has rank " +
                                   std::to_string(rank) + ", expected 1");
  }
  if (count > kMaxStringListEntries) {
    return Status::InvalidArgument(std::string("attribute '") + name + "' lists " +
                                   std::to_string(count) + " strings, expected at most " +
                                   std::to_string(kMaxStringListEntries));
  }
  if (H5Tis_variable_str(file_type.get()) > 0) {
    std::vector<char*> pointers(count, nullptr);
    H5Handle type = VariableStringType();
    if (count > 0 && H5Aread(attr.get(), type.get(), pointers.data()) < 0) {
      return Status::Corrupt(std::string("cannot read attribute '") + name + "'");
    }
    for (char* p : pointers) values->push_back(p == nullptr ? "" : p);
    if (count > 0) H5Dvlen_reclaim(type.get(), space.get(), H5P_DEFAULT, pointers.data());
  } else {
    // Fixed-length strings (numpy 'S' arrays).
    const size_t size = H5Tget_size(file_type.get());
    std::vector<char> buffer(count * size + 1, '\0');
    H5Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(type.get(), size);
    if (count > 0 && H5Aread(attr.get(), type.get(), buffer.data()) < 0) {
      return Status::Corrupt(std::string("cannot read attribute '") + name + "'");
    }
    for (hsize_t i = 0; i < count; ++i) {
      const char* start = buffer.data() + i * size;
      size_t len = 0;
      while (len < size && start[len] != '\0') ++len;
      values->emplace_back(start, len);
    }
  }
  *present = true;
  return Status::Ok();
}

}  // namespace pn4d::datasets
