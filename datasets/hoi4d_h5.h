// HDF5 datasets in the HOI4D action-segmentation layout:
//   pcd          (n, T, N, 3) float32   the points of every frame
//   center       (n, T, 3)    float32   the centroid of every frame
//   label        (n, T)       int64     per-frame action labels
// and, written by pn4d and optional on read:
//   point_label  (n, T, N)    int16     per-point semantic labels
//   clip_label   (n)          int64     per-episode task labels
//   intensity, time (n, T, N) float32 and ring (n, T, N) int16: LiDAR fields
// with the class names as string-array attributes `action_classes`,
// `clip_classes` and `point_classes` of the root group. Datasets are chunked
// along episodes and frames with Fletcher-32 checksums, so a damaged chunk is
// reported instead of read as garbage; the reader accepts any float type for
// points and any integer type for labels (HDF5 converts).
//
// Hoi4dReader opens one or several files as one split (HOI4D ships
// train1..4.h5) and reads episode i on demand, one HDF5 chunk at a time, so a
// split larger than memory streams. Its methods are const and safe to call
// from several threads at once (HDF5 calls are serialised inside this module).
// Hoi4dWriter appends episodes to a new file; it is not thread-safe.
//
// Every error names the file, the dataset and, where it applies, the episode
// index.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/status.h"
#include "datasets/episode.h"

namespace pn4d::datasets {

class Hoi4dReader {
 public:
  // Opens the files as one split: episodes are numbered across the files in
  // the order given. Every file must have the same T and N and the same class
  // name attributes. Checks ranks and shapes of every dataset present, and
  // that every frame label and clip label lies within the named classes.
  static Status Open(const std::vector<std::string>& paths, std::unique_ptr<Hoi4dReader>* out);
  static Status Open(const std::string& path, std::unique_ptr<Hoi4dReader>* out);
  ~Hoi4dReader();

  int64_t num_episodes() const { return total_episodes_; }
  int num_frames() const { return frames_; }  // T
  int num_points() const { return points_; }  // N
  bool has_point_labels() const { return has_point_labels_; }
  bool has_clip_labels() const { return has_clip_labels_; }
  bool has_lidar_fields() const { return has_lidar_; }
  // Names from the attributes; empty lists for a bare HOI4D file.
  const ClassNames& classes() const { return classes_; }
  // Class counts: the number of names, or (no names) one more than the
  // largest label in the split. Point classes come from the names only
  // (per-point labels are too large to scan at Open): 0 when unnamed.
  int num_action_classes() const { return num_action_classes_; }
  int num_clip_classes() const { return num_clip_classes_; }
  int num_point_classes() const { return num_point_classes_; }

  // Reads episode `index` in [0, num_episodes()). Per-point labels are
  // range-checked here, as they are too large to check at Open.
  Status Read(int64_t index, Episode* out) const;

 private:
  struct File;
  Hoi4dReader() = default;
  std::vector<std::unique_ptr<File>> files_;
  int64_t total_episodes_ = 0;
  int frames_ = 0;
  int points_ = 0;
  bool has_point_labels_ = false;
  bool has_clip_labels_ = false;
  bool has_lidar_ = false;
  ClassNames classes_;
  int num_action_classes_ = 0;
  int num_clip_classes_ = 0;
  int num_point_classes_ = 0;
};

class Hoi4dWriter {
 public:
  struct Options {
    int frames = 0;  // T of every episode
    int points = 0;  // N of every frame
    ClassNames classes;
    bool point_labels = true;   // write point_label (episodes must carry them)
    bool clip_labels = true;    // write clip_label
    bool lidar_fields = false;  // write intensity / ring / time
    int deflate_level = 0;      // 0 = no compression; 1-9 gzip level
  };

  // Creates (truncates) `path`.
  static Status Create(const std::string& path, const Options& options,
                       std::unique_ptr<Hoi4dWriter>* out);
  ~Hoi4dWriter();  // closes the file if Close was not called

  // Appends one episode; it must match Options (T, N, labels present, labels
  // in range of the class names).
  Status Append(const Episode& episode);
  // Flushes and closes; further calls to Append fail.
  Status Close();
  int64_t episodes_written() const { return written_; }

 private:
  struct Impl;
  Hoi4dWriter() = default;
  std::unique_ptr<Impl> impl_;
  int64_t written_ = 0;
};

}  // namespace pn4d::datasets
