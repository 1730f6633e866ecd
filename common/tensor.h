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

}  // namespace pn4d
