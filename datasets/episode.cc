#include "datasets/episode.h"

#include <string>

namespace pn4d::datasets {
namespace {

Status CheckLabel(int label, size_t count, const char* field, size_t frame) {
  if (count == 0) return Status::Ok();
  if (label < 0 || static_cast<size_t>(label) >= count) {
    return Status::InvalidArgument(std::string(field) + " of frame " + std::to_string(frame) +
                                   " is " + std::to_string(label) + ", expected [0, " +
                                   std::to_string(count) + ")");
  }
  return Status::Ok();
}

}  // namespace

Status Episode::Validate(const ClassNames& classes) const {
  const std::string where = "episode " + std::to_string(id) + ": ";
  const size_t t = frames.size();
  if (action_labels.size() != t) {
    return Status::InvalidArgument(where + "action_labels has " +
                                   std::to_string(action_labels.size()) + " entries, expected " +
                                   std::to_string(t) + " (one per frame)");
  }
  if (centers.rows() != static_cast<Eigen::Index>(t)) {
    return Status::InvalidArgument(where + "centers has " + std::to_string(centers.rows()) +
                                   " rows, expected " + std::to_string(t));
  }
  if (!point_labels.empty() && point_labels.size() != t) {
    return Status::InvalidArgument(where + "point_labels has " +
                                   std::to_string(point_labels.size()) + " frames, expected " +
                                   std::to_string(t));
  }
  if (!lidar.empty() && lidar.size() != t) {
    return Status::InvalidArgument(where + "lidar has " + std::to_string(lidar.size()) +
                                   " frames, expected " + std::to_string(t));
  }
  for (size_t f = 0; f < t; ++f) {
    const size_t n = static_cast<size_t>(frames[f].rows());
    PN4D_RETURN_IF_ERROR(
        CheckLabel(action_labels[f], classes.action.size(), "action label", f).WithContext(where));
    if (!point_labels.empty()) {
      if (point_labels[f].size() != n) {
        return Status::InvalidArgument(where + "point_labels of frame " + std::to_string(f) +
                                       " has " + std::to_string(point_labels[f].size()) +
                                       " entries, expected " + std::to_string(n));
      }
      for (int label : point_labels[f]) {
        PN4D_RETURN_IF_ERROR(
            CheckLabel(label, classes.point.size(), "point label", f).WithContext(where));
      }
    }
    if (!lidar.empty()) {
      const LidarFields& l = lidar[f];
      if (l.intensity.size() != n || l.ring.size() != n || l.time.size() != n) {
        return Status::InvalidArgument(where + "lidar fields of frame " + std::to_string(f) +
                                       " do not have one entry per point (" + std::to_string(n) +
                                       ")");
      }
    }
  }
  if (clip_label >= 0 && !classes.clip.empty() &&
      static_cast<size_t>(clip_label) >= classes.clip.size()) {
    return Status::InvalidArgument(where + "clip label " + std::to_string(clip_label) +
                                   " is out of range [0, " + std::to_string(classes.clip.size()) +
                                   ")");
  }
  return Status::Ok();
}

PointCloud FrameCenters(const std::vector<PointCloud>& frames) {
  PointCloud centers(static_cast<Eigen::Index>(frames.size()), 3);
  for (size_t f = 0; f < frames.size(); ++f) {
    if (frames[f].rows() == 0) {
      centers.row(static_cast<Eigen::Index>(f)).setZero();
    } else {
      centers.row(static_cast<Eigen::Index>(f)) = frames[f].colwise().mean();
    }
  }
  return centers;
}

}  // namespace pn4d::datasets
