// Dense float32 tensors on Eigen, the types every pn4d module shares.
// Row-major throughout: a point cloud or a feature map is one row per point
// (or per frame), one column per channel, and a weight is [out, in] as in
// PyTorch, so that the trainer's tensors load without a transpose.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace pn4d {

using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec = Eigen::VectorXf;                                                  // column vector
using RowVec = Eigen::RowVectorXf;                                            // one row of a Mat
using PointCloud = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;  // N x 3 xyz

using MatMap = Eigen::Map<Mat>;
using ConstMatMap = Eigen::Map<const Mat>;
// Read-only rows of any row-major float matrix (a Mat, a MatMap, a block of
// whole rows or leading columns): inner stride 1, any row stride, no copy.
using ConstMatRef = Eigen::Ref<const Mat>;

// Scratch rows that keep their memory. Rows(r, c) views the buffer's first
// r * c floats as an r x c matrix, and grows the buffer only past its
// largest request so far. (A Mat gives its buffer back and takes a new one
// at every resize that changes its size: a batch whose size changes from
// step to step would allocate at every step.) The view is aligned as a
// Mat's data is, and its rows are contiguous, as a Mat's are, so arithmetic
// on it gives the same bits. A view is valid until the next Rows() or swap.
class RowBuffer {
 public:
  MatMap Rows(int rows, int cols) {
    const Eigen::Index n = static_cast<Eigen::Index>(rows) * cols;
    if (storage_.size() < n) storage_.resize(n);
    return MatMap(storage_.data(), rows, cols);
  }
  void swap(RowBuffer& other) noexcept { storage_.swap(other.storage_); }

 private:
  Eigen::VectorXf storage_;
};

}  // namespace pn4d
