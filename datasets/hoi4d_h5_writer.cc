#include <algorithm>
#include <string>
#include <vector>

#include "datasets/hdf5_handle.h"
#include "datasets/hoi4d_h5.h"

namespace pn4d::datasets {

namespace {

// One extendible dataset of shape (n, inner...), grown by one episode per
// Append.
struct Extendible {
  H5Handle dataset;
  std::vector<hsize_t> inner;  // the dims after n
};

// Chunks of about 1 MiB: an episode (or a group of frames) per chunk, so
// reading episode i touches only its own chunks.
std::vector<hsize_t> ChunkDims(const std::vector<hsize_t>& inner, size_t element_size) {
  std::vector<hsize_t> chunk = {1};
  for (hsize_t d : inner) chunk.push_back(d);
  if (inner.size() >= 2) {
    hsize_t frame_bytes = element_size;
    for (size_t i = 1; i < inner.size(); ++i) frame_bytes *= inner[i];
    const hsize_t frames =
        std::clamp<hsize_t>((1u << 20) / std::max<hsize_t>(frame_bytes, 1), 1, inner[0]);
    chunk[1] = frames;
  }
  return chunk;
}

Status CreateExtendible(hid_t file, const char* name, hid_t file_type, size_t element_size,
                        const std::vector<hsize_t>& inner, int deflate, Extendible* out) {
  std::vector<hsize_t> dims = {0}, maxdims = {H5S_UNLIMITED};
  for (hsize_t d : inner) {
    dims.push_back(d);
    maxdims.push_back(d);
  }
  H5Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), maxdims.data()),
                 H5Sclose);
  H5Handle props(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  const std::vector<hsize_t> chunk = ChunkDims(inner, element_size);
  H5Pset_chunk(props.get(), static_cast<int>(chunk.size()), chunk.data());
  if (deflate > 0) {
    H5Pset_shuffle(props.get());
    H5Pset_deflate(props.get(), static_cast<unsigned>(deflate));
  }
  H5Pset_fletcher32(props.get());
  out->dataset = H5Handle(
      H5Dcreate2(file, name, file_type, space.get(), H5P_DEFAULT, props.get(), H5P_DEFAULT),
      H5Dclose);
  out->inner = inner;
  if (!out->dataset.valid())
    return Status::IoError(std::string("cannot create dataset '") + name + "'");
  return Status::Ok();
}

// Writes `data` (one episode) at row `index`, growing the dataset.
Status AppendRow(Extendible& e, hsize_t index, hid_t memory_type, const void* data,
                 const char* name) {
  std::vector<hsize_t> dims = {index + 1}, start = {index}, count = {1};
  for (hsize_t d : e.inner) {
    dims.push_back(d);
    start.push_back(0);
    count.push_back(d);
  }
  if (H5Dset_extent(e.dataset.get(), dims.data()) < 0) {
    return Status::IoError(std::string("cannot extend dataset '") + name + "'");
  }
  H5Handle file_space(H5Dget_space(e.dataset.get()), H5Sclose);
  H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(),
                      nullptr);
  H5Handle memory_space(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr),
                        H5Sclose);
  if (H5Dwrite(e.dataset.get(), memory_type, memory_space.get(), file_space.get(), H5P_DEFAULT,
               data) < 0) {
    return Status::IoError(std::string("cannot write dataset '") + name + "' at episode " +
                           std::to_string(index));
  }
  return Status::Ok();
}

}  // namespace

struct Hoi4dWriter::Impl {
  std::string path;
  Options options;
  H5Handle file;
  Extendible pcd, center, label, point_label, clip_label, intensity, ring, time;
  // Staging buffers, reused across episodes.
  std::vector<float> points;
  std::vector<int64_t> labels;
  std::vector<int16_t> point_labels;
  std::vector<float> floats;
  std::vector<int16_t> rings;
};

Status Hoi4dWriter::Create(const std::string& path, const Options& options,
                           std::unique_ptr<Hoi4dWriter>* out) {
  if (options.frames <= 0 || options.points <= 0) {
    return Status::InvalidArgument(
        path + ": writer needs frames > 0 and points > 0, got T=" + std::to_string(options.frames) +
        " N=" + std::to_string(options.points));
  }
  if (options.deflate_level < 0 || options.deflate_level > 9) {
    return Status::InvalidArgument(path + ": deflate level " +
                                   std::to_string(options.deflate_level) + ", expected 0-9");
  }
  auto lock = LockHdf5();
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  impl->options = options;
  impl->file = H5Handle(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
  if (!impl->file.valid()) return Status::IoError(path + ": cannot create the file");
  const hsize_t t = static_cast<hsize_t>(options.frames), n = static_cast<hsize_t>(options.points);
  const hid_t f = impl->file.get();
  const int z = options.deflate_level;
  Status s = CreateExtendible(f, "pcd", H5T_IEEE_F32LE, 4, {t, n, 3}, z, &impl->pcd);
  if (s.ok()) s = CreateExtendible(f, "center", H5T_IEEE_F32LE, 4, {t, 3}, z, &impl->center);
  if (s.ok()) s = CreateExtendible(f, "label", H5T_STD_I64LE, 8, {t}, z, &impl->label);
  if (s.ok() && options.point_labels) {
    s = CreateExtendible(f, "point_label", H5T_STD_I16LE, 2, {t, n}, z, &impl->point_label);
  }
  if (s.ok() && options.clip_labels) {
    s = CreateExtendible(f, "clip_label", H5T_STD_I64LE, 8, {}, z, &impl->clip_label);
  }
  if (s.ok() && options.lidar_fields) {
    s = CreateExtendible(f, "intensity", H5T_IEEE_F32LE, 4, {t, n}, z, &impl->intensity);
    if (s.ok()) s = CreateExtendible(f, "ring", H5T_STD_I16LE, 2, {t, n}, z, &impl->ring);
    if (s.ok()) s = CreateExtendible(f, "time", H5T_IEEE_F32LE, 4, {t, n}, z, &impl->time);
  }
  if (s.ok() && !options.classes.action.empty()) {
    s = WriteStringListAttribute(f, "action_classes", options.classes.action);
  }
  if (s.ok() && !options.classes.clip.empty()) {
    s = WriteStringListAttribute(f, "clip_classes", options.classes.clip);
  }
  if (s.ok() && !options.classes.point.empty()) {
    s = WriteStringListAttribute(f, "point_classes", options.classes.point);
  }
  if (!s.ok()) return s.WithContext(path);
  out->reset(new Hoi4dWriter());
  (*out)->impl_ = std::move(impl);
  return Status::Ok();
}

Hoi4dWriter::~Hoi4dWriter() { (void)Close(); }

Status Hoi4dWriter::Append(const Episode& e) {
  if (impl_ == nullptr) return Status::InvalidArgument("Hoi4dWriter: Append after Close");
  Impl& w = *impl_;
  const Options& o = w.options;
  const std::string where =
      w.path + ": episode " + std::to_string(e.id) + " (row " + std::to_string(written_) + ")";
  if (e.num_frames() != o.frames) {
    return Status::InvalidArgument(where + " has " + std::to_string(e.num_frames()) +
                                   " frames, expected " + std::to_string(o.frames));
  }
  for (int f = 0; f < o.frames; ++f) {
    if (e.frames[f].rows() != o.points) {
      return Status::InvalidArgument(where + ": frame " + std::to_string(f) + " has " +
                                     std::to_string(e.frames[f].rows()) + " points, expected " +
                                     std::to_string(o.points));
    }
  }
  if (o.point_labels && !e.has_point_labels()) {
    return Status::InvalidArgument(where + " has no point labels; the file expects them");
  }
  if (o.clip_labels && e.clip_label < 0) {
    return Status::InvalidArgument(where + " has no clip label; the file expects one");
  }
  if (o.lidar_fields && e.lidar.size() != static_cast<size_t>(o.frames)) {
    return Status::InvalidArgument(where + " has no LiDAR fields; the file expects them");
  }
  PN4D_RETURN_IF_ERROR(e.Validate(o.classes).WithContext(w.path));

  const size_t t = static_cast<size_t>(o.frames), n = static_cast<size_t>(o.points);
  w.points.resize(t * n * 3);
  for (size_t f = 0; f < t; ++f) {
    std::copy(e.frames[f].data(), e.frames[f].data() + n * 3, w.points.begin() + f * n * 3);
  }
  w.floats.resize(t * 3);
  const PointCloud centers =
      e.centers.rows() == static_cast<Eigen::Index>(t) ? e.centers : FrameCenters(e.frames);
  std::copy(centers.data(), centers.data() + t * 3, w.floats.begin());
  w.labels.assign(e.action_labels.begin(), e.action_labels.end());

  auto lock = LockHdf5();
  const hsize_t row = static_cast<hsize_t>(written_);
  Status s = AppendRow(w.pcd, row, H5T_NATIVE_FLOAT, w.points.data(), "pcd");
  if (s.ok()) s = AppendRow(w.center, row, H5T_NATIVE_FLOAT, w.floats.data(), "center");
  if (s.ok()) s = AppendRow(w.label, row, H5T_NATIVE_INT64, w.labels.data(), "label");
  if (s.ok() && o.point_labels) {
    w.point_labels.resize(t * n);
    for (size_t f = 0; f < t; ++f) {
      std::copy(e.point_labels[f].begin(), e.point_labels[f].end(), w.point_labels.begin() + f * n);
    }
    s = AppendRow(w.point_label, row, H5T_NATIVE_INT16, w.point_labels.data(), "point_label");
  }
  if (s.ok() && o.clip_labels) {
    const int64_t clip = e.clip_label;
    s = AppendRow(w.clip_label, row, H5T_NATIVE_INT64, &clip, "clip_label");
  }
  if (s.ok() && o.lidar_fields) {
    w.floats.resize(t * n);
    w.rings.resize(t * n);
    for (size_t f = 0; f < t; ++f) {
      std::copy(e.lidar[f].intensity.begin(), e.lidar[f].intensity.end(), w.floats.begin() + f * n);
    }
    s = AppendRow(w.intensity, row, H5T_NATIVE_FLOAT, w.floats.data(), "intensity");
    for (size_t f = 0; s.ok() && f < t; ++f) {
      std::copy(e.lidar[f].time.begin(), e.lidar[f].time.end(), w.floats.begin() + f * n);
      std::transform(e.lidar[f].ring.begin(), e.lidar[f].ring.end(), w.rings.begin() + f * n,
                     [](uint16_t r) { return static_cast<int16_t>(r); });
    }
    if (s.ok()) s = AppendRow(w.time, row, H5T_NATIVE_FLOAT, w.floats.data(), "time");
    if (s.ok()) s = AppendRow(w.ring, row, H5T_NATIVE_INT16, w.rings.data(), "ring");
  }
  if (!s.ok()) return s.WithContext(w.path);
  ++written_;
  return Status::Ok();
}

Status Hoi4dWriter::Close() {
  if (impl_ == nullptr) return Status::Ok();
  auto lock = LockHdf5();
  const std::string path = impl_->path;
  const bool flushed = H5Fflush(impl_->file.get(), H5F_SCOPE_GLOBAL) >= 0;
  impl_.reset();  // closes the datasets, then the file
  if (!flushed) return Status::IoError(path + ": cannot flush the file");
  return Status::Ok();
}

}  // namespace pn4d::datasets
