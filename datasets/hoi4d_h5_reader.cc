#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "datasets/hdf5_handle.h"
#include "datasets/hoi4d_h5.h"

namespace pn4d::datasets {

struct Hoi4dReader::File {
  std::string path;
  H5Handle file;
  H5Handle pcd, center, point_label, intensity, ring, time;
  int64_t episodes = 0;
  int64_t first = 0;  // index of its first episode in the split
  // Small enough to hold for every episode: checked once at Open.
  std::vector<int64_t> labels;       // episodes x T
  std::vector<int64_t> clip_labels;  // episodes, empty when absent
};

namespace {

std::string Shape(const std::vector<hsize_t>& dims) {
  std::string s = "(";
  for (size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
  return s + ")";
}

// Opens dataset `name`, checks its rank and type class, returns its dims.
// *present = false when it does not exist (an error only if `required`).
Status OpenDataset(hid_t file, const std::string& path, const char* name, int rank,
                   H5T_class_t type_class, const char* expected, bool required, H5Handle* out,
                   std::vector<hsize_t>* dims, bool* present) {
  *present = false;
  const htri_t exists = H5Lexists(file, name, H5P_DEFAULT);
  if (exists < 0) return Status::Corrupt(path + ": cannot look up dataset '" + name + "'");
  if (exists == 0) {
    if (!required) return Status::Ok();
    return Status::NotFound(path + ": dataset '" + name + "' is missing, expected " + expected);
  }
  *out = H5Handle(H5Dopen2(file, name, H5P_DEFAULT), H5Dclose);
  if (!out->valid()) {
    return Status::Corrupt(path + ": dataset '" + name + "' cannot be opened (corrupt file?)");
  }
  H5Handle space(H5Dget_space(out->get()), H5Sclose);
  const int actual = H5Sget_simple_extent_ndims(space.get());
  if (actual != rank) {
    return Status::InvalidArgument(path + ": dataset '" + name + "' has rank " +
                                   std::to_string(actual) + ", expected " + expected);
  }
  dims->assign(static_cast<size_t>(rank), 0);
  H5Sget_simple_extent_dims(space.get(), dims->data(), nullptr);
  H5Handle type(H5Dget_type(out->get()), H5Tclose);
  if (H5Tget_class(type.get()) != type_class) {
    return Status::InvalidArgument(path + ": dataset '" + name + "' has the wrong element type, " +
                                   "expected " + expected);
  }
  *present = true;
  return Status::Ok();
}

// Reads rows [row, row + 1) of a dataset whose row is `inner` elements.
Status ReadRow(const H5Handle& dataset, int64_t row, hid_t memory_type, void* data,
               const std::string& path, const char* name, int64_t episode) {
  H5Handle file_space(H5Dget_space(dataset.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(file_space.get());
  std::vector<hsize_t> dims(static_cast<size_t>(rank));
  H5Sget_simple_extent_dims(file_space.get(), dims.data(), nullptr);
  std::vector<hsize_t> start(dims.size(), 0), count = dims;
  start[0] = static_cast<hsize_t>(row);
  count[0] = 1;
  H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(),
                      nullptr);
  H5Handle memory_space(H5Screate_simple(rank, count.data(), nullptr), H5Sclose);
  if (H5Dread(dataset.get(), memory_type, memory_space.get(), file_space.get(), H5P_DEFAULT, data) <
      0) {
    return Status::Corrupt(path + ": dataset '" + name + "', episode " + std::to_string(episode) +
                           ": read failed (truncated or corrupt file, or a checksum mismatch)");
  }
  return Status::Ok();
}

Status ReadAll(const H5Handle& dataset, std::vector<int64_t>* out, size_t count,
               const std::string& path, const char* name) {
  out->assign(count, 0);
  if (count == 0) return Status::Ok();
  if (H5Dread(dataset.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, out->data()) < 0) {
    return Status::Corrupt(path + ": dataset '" + name +
                           "' cannot be read (truncated or corrupt file)");
  }
  return Status::Ok();
}

Status CheckNames(const std::string& first_path, const std::vector<std::string>& first,
                  const std::string& path, const std::vector<std::string>& names,
                  const char* attribute) {
  if (first != names) {
    return Status::InvalidArgument(path + ": attribute '" + attribute + "' differs from " +
                                   first_path +
                                   "'s; files of one split must name the same classes");
  }
  return Status::Ok();
}

}  // namespace

Hoi4dReader::~Hoi4dReader() {
  auto lock = LockHdf5();
  files_.clear();
}

Status Hoi4dReader::Open(const std::string& path, std::unique_ptr<Hoi4dReader>* out) {
  return Open(std::vector<std::string>{path}, out);
}

Status Hoi4dReader::Open(const std::vector<std::string>& paths, std::unique_ptr<Hoi4dReader>* out) {
  if (paths.empty()) return Status::InvalidArgument("Hoi4dReader: no files given");
  auto lock = LockHdf5();
  std::unique_ptr<Hoi4dReader> r(new Hoi4dReader());
  int64_t max_label = -1, max_clip = -1;
  for (size_t fi = 0; fi < paths.size(); ++fi) {
    const std::string& path = paths[fi];
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      return Status::NotFound(path + ": no such file");
    }
    auto f = std::make_unique<File>();
    f->path = path;
    f->file = H5Handle(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
    if (!f->file.valid()) {
      return Status::Corrupt(path + ": not a readable HDF5 file (truncated or corrupt?)");
    }
    const hid_t h = f->file.get();
    std::vector<hsize_t> pcd_dims, center_dims, label_dims, dims;
    H5Handle label_ds, clip_ds;
    bool present = false;
    PN4D_RETURN_IF_ERROR(OpenDataset(h, path, "pcd", 4, H5T_FLOAT, "(n, T, N, 3) float", true,
                                     &f->pcd, &pcd_dims, &present));
    if (pcd_dims[3] != 3) {
      return Status::InvalidArgument(path + ": dataset 'pcd' has shape " + Shape(pcd_dims) +
                                     ", expected (n, T, N, 3)");
    }
    const hsize_t n = pcd_dims[0], t = pcd_dims[1], np = pcd_dims[2];
    PN4D_RETURN_IF_ERROR(OpenDataset(h, path, "center", 3, H5T_FLOAT, "(n, T, 3) float", true,
                                     &f->center, &center_dims, &present));
    if (center_dims != std::vector<hsize_t>{n, t, 3}) {
      return Status::InvalidArgument(path + ": dataset 'center' has shape " + Shape(center_dims) +
                                     ", expected " + Shape({n, t, 3}) + " to match 'pcd'");
    }
    PN4D_RETURN_IF_ERROR(OpenDataset(h, path, "label", 2, H5T_INTEGER, "(n, T) integer", true,
                                     &label_ds, &label_dims, &present));
    if (label_dims != std::vector<hsize_t>{n, t}) {
      return Status::InvalidArgument(path + ": dataset 'label' has shape " + Shape(label_dims) +
                                     ", expected " + Shape({n, t}) + " to match 'pcd'");
    }
    bool has_points = false, has_clip = false, has_lidar = false;
    PN4D_RETURN_IF_ERROR(OpenDataset(h, path, "point_label", 3, H5T_INTEGER, "(n, T, N) integer",
                                     false, &f->point_label, &dims, &has_points));
    if (has_points && dims != std::vector<hsize_t>{n, t, np}) {
      return Status::InvalidArgument(path + ": dataset 'point_label' has shape " + Shape(dims) +
                                     ", expected " + Shape({n, t, np}) + " to match 'pcd'");
    }
    PN4D_RETURN_IF_ERROR(OpenDataset(h, path, "clip_label", 1, H5T_INTEGER, "(n) integer", false,
                                     &clip_ds, &dims, &has_clip));
    if (has_clip && dims != std::vector<hsize_t>{n}) {
      return Status::InvalidArgument(path + ": dataset 'clip_label' has shape " + Shape(dims) +
                                     ", expected " + Shape({n}) + " to match 'pcd'");
    }
    PN4D_RETURN_IF_ERROR(OpenDataset(h, path, "intensity", 3, H5T_FLOAT, "(n, T, N) float", false,
                                     &f->intensity, &dims, &has_lidar));
    if (has_lidar) {
      const std::vector<hsize_t> want = {n, t, np};
      bool ok = dims == want;
      PN4D_RETURN_IF_ERROR(OpenDataset(h, path, "ring", 3, H5T_INTEGER, "(n, T, N) integer", true,
                                       &f->ring, &dims, &present));
      ok = ok && dims == want;
      PN4D_RETURN_IF_ERROR(OpenDataset(h, path, "time", 3, H5T_FLOAT, "(n, T, N) float", true,
                                       &f->time, &dims, &present));
      ok = ok && dims == want;
      if (!ok) {
        return Status::InvalidArgument(path + ": LiDAR datasets 'intensity', 'ring', 'time' " +
                                       "must all have shape " + Shape(want));
      }
    }

    ClassNames names;
    bool named = false;
    PN4D_RETURN_IF_ERROR(
        ReadStringListAttribute(h, "action_classes", &names.action, &named).WithContext(path));
    PN4D_RETURN_IF_ERROR(
        ReadStringListAttribute(h, "clip_classes", &names.clip, &named).WithContext(path));
    PN4D_RETURN_IF_ERROR(
        ReadStringListAttribute(h, "point_classes", &names.point, &named).WithContext(path));

    PN4D_RETURN_IF_ERROR(ReadAll(label_ds, &f->labels, n * t, path, "label"));
    if (has_clip) PN4D_RETURN_IF_ERROR(ReadAll(clip_ds, &f->clip_labels, n, path, "clip_label"));
    for (size_t i = 0; i < f->labels.size(); ++i) {
      const int64_t v = f->labels[i];
      const bool bad =
          v < 0 || (!names.action.empty() && v >= static_cast<int64_t>(names.action.size()));
      if (bad) {
        return Status::InvalidArgument(
            path + ": dataset 'label', episode " + std::to_string(i / t) + " frame " +
            std::to_string(i % t) + ": label " + std::to_string(v) +
            " out of range, expected [0, " +
            (names.action.empty() ? std::string("inf") : std::to_string(names.action.size())) +
            ")");
      }
      max_label = std::max(max_label, v);
    }
    for (size_t i = 0; i < f->clip_labels.size(); ++i) {
      const int64_t v = f->clip_labels[i];
      if (v < 0 || (!names.clip.empty() && v >= static_cast<int64_t>(names.clip.size()))) {
        return Status::InvalidArgument(
            path + ": dataset 'clip_label', episode " + std::to_string(i) + ": label " +
            std::to_string(v) + " out of range, expected [0, " +
            (names.clip.empty() ? std::string("inf") : std::to_string(names.clip.size())) + ")");
      }
      max_clip = std::max(max_clip, v);
    }

    if (fi == 0) {
      r->frames_ = static_cast<int>(t);
      r->points_ = static_cast<int>(np);
      r->has_point_labels_ = has_points;
      r->has_clip_labels_ = has_clip;
      r->has_lidar_ = has_lidar;
      r->classes_ = names;
    } else {
      const std::string& first = paths[0];
      if (static_cast<int>(t) != r->frames_ || static_cast<int>(np) != r->points_) {
        return Status::InvalidArgument(
            path + ": episodes are (T=" + std::to_string(t) + ", N=" + std::to_string(np) +
            "), but " + first + " has (T=" + std::to_string(r->frames_) +
            ", N=" + std::to_string(r->points_) + "); one split needs one shape");
      }
      PN4D_RETURN_IF_ERROR(
          CheckNames(first, r->classes_.action, path, names.action, "action_classes"));
      PN4D_RETURN_IF_ERROR(CheckNames(first, r->classes_.clip, path, names.clip, "clip_classes"));
      PN4D_RETURN_IF_ERROR(
          CheckNames(first, r->classes_.point, path, names.point, "point_classes"));
      // A label kind is available for the split only if every file has it.
      r->has_point_labels_ = r->has_point_labels_ && has_points;
      r->has_clip_labels_ = r->has_clip_labels_ && has_clip;
      r->has_lidar_ = r->has_lidar_ && has_lidar;
    }
    f->episodes = static_cast<int64_t>(n);
    f->first = r->total_episodes_;
    r->total_episodes_ += f->episodes;
    r->files_.push_back(std::move(f));
  }
  r->num_action_classes_ = r->classes_.action.empty() ? static_cast<int>(max_label + 1)
                                                      : static_cast<int>(r->classes_.action.size());
  r->num_clip_classes_ = r->classes_.clip.empty() ? static_cast<int>(max_clip + 1)
                                                  : static_cast<int>(r->classes_.clip.size());
  r->num_point_classes_ = static_cast<int>(r->classes_.point.size());
  *out = std::move(r);
  return Status::Ok();
}

Status Hoi4dReader::Read(int64_t index, Episode* out) const {
  if (index < 0 || index >= total_episodes_) {
    return Status::InvalidArgument("Hoi4dReader: episode " + std::to_string(index) +
                                   " out of range, the split has " +
                                   std::to_string(total_episodes_));
  }
  const auto it =
      std::upper_bound(files_.begin(), files_.end(), index,
                       [](int64_t i, const std::unique_ptr<File>& f) { return i < f->first; });
  const File& f = **(it - 1);
  const int64_t row = index - f.first;
  const size_t t = static_cast<size_t>(frames_), n = static_cast<size_t>(points_);

  std::vector<float> points(t * n * 3), centers(t * 3);
  std::vector<int16_t> point_labels;
  std::vector<float> intensity, time;
  std::vector<int16_t> ring;
  {
    auto lock = LockHdf5();
    PN4D_RETURN_IF_ERROR(ReadRow(f.pcd, row, H5T_NATIVE_FLOAT, points.data(), f.path, "pcd", row));
    PN4D_RETURN_IF_ERROR(
        ReadRow(f.center, row, H5T_NATIVE_FLOAT, centers.data(), f.path, "center", row));
    if (has_point_labels_) {
      point_labels.resize(t * n);
      PN4D_RETURN_IF_ERROR(ReadRow(f.point_label, row, H5T_NATIVE_INT16, point_labels.data(),
                                   f.path, "point_label", row));
    }
    if (has_lidar_) {
      intensity.resize(t * n);
      time.resize(t * n);
      ring.resize(t * n);
      PN4D_RETURN_IF_ERROR(
          ReadRow(f.intensity, row, H5T_NATIVE_FLOAT, intensity.data(), f.path, "intensity", row));
      PN4D_RETURN_IF_ERROR(
          ReadRow(f.time, row, H5T_NATIVE_FLOAT, time.data(), f.path, "time", row));
      PN4D_RETURN_IF_ERROR(
          ReadRow(f.ring, row, H5T_NATIVE_INT16, ring.data(), f.path, "ring", row));
    }
  }

  out->id = index;
  out->frames.resize(t);
  out->centers.resize(static_cast<Eigen::Index>(t), 3);
  std::copy(centers.begin(), centers.end(), out->centers.data());
  out->action_labels.resize(t);
  out->point_labels.clear();
  out->lidar.clear();
  for (size_t k = 0; k < t; ++k) {
    out->frames[k].resize(static_cast<Eigen::Index>(n), 3);
    std::copy(points.begin() + k * n * 3, points.begin() + (k + 1) * n * 3, out->frames[k].data());
    out->action_labels[k] = static_cast<int>(f.labels[static_cast<size_t>(row) * t + k]);
  }
  if (has_point_labels_) {
    out->point_labels.resize(t);
    const int64_t classes = num_point_classes_;
    for (size_t k = 0; k < t; ++k) {
      out->point_labels[k].resize(n);
      for (size_t i = 0; i < n; ++i) {
        const int v = point_labels[k * n + i];
        if (v < 0 || (classes > 0 && v >= classes)) {
          return Status::InvalidArgument(
              f.path + ": dataset 'point_label', episode " + std::to_string(row) + " frame " +
              std::to_string(k) + " point " + std::to_string(i) + ": label " + std::to_string(v) +
              " out of range, expected [0, " +
              (classes > 0 ? std::to_string(classes) : std::string("inf")) + ")");
        }
        out->point_labels[k][i] = v;
      }
    }
  }
  if (has_lidar_) {
    out->lidar.resize(t);
    for (size_t k = 0; k < t; ++k) {
      LidarFields& l = out->lidar[k];
      l.intensity.assign(intensity.begin() + k * n, intensity.begin() + (k + 1) * n);
      l.time.assign(time.begin() + k * n, time.begin() + (k + 1) * n);
      l.ring.resize(n);
      for (size_t i = 0; i < n; ++i) l.ring[i] = static_cast<uint16_t>(ring[k * n + i]);
    }
  }
  out->clip_label =
      has_clip_labels_ ? static_cast<int>(f.clip_labels[static_cast<size_t>(row)]) : -1;
  return Status::Ok();
}

}  // namespace pn4d::datasets
