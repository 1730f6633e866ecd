// Checks a batch request passes before any copy or model work: its ids, its
// frame count, each frame's points and the points of all its frames
// together (batch.max_total_points), or for a range request its stream id
// and range. Pure; safe from any thread.
#pragma once

#include "common/status.h"
#include "pn4d_batch.h"
#include "service/sample_bounds.h"

namespace pn4d::service {

// The message names the field and the config limit.
Status ValidateBatchRequest(const msg::BatchRequest& request, const BatchLimits& limits);

}  // namespace pn4d::service
