// The action script of a Synth4D episode: a task becomes a sequence of
// actions with random durations, each moving the hand (and what it holds)
// from one kinematic state to the next with a smooth, time-symmetric profile.
// Because every motion profile p satisfies p(1-u) = 1 - p(u), the second
// member of a mirrored pair (retract after reach, place after lift, release
// after grasp, pull against push) passes through the very states of the
// first in reverse order: single frames cannot tell them apart. Internal to
// the generator; pure functions.
#pragma once

#include <vector>

#include "datasets/rng.h"
#include "datasets/synth4d_scene.h"

namespace pn4d::datasets {

struct PlannedEpisode {
  std::vector<FrameState> states;  // one per frame
  std::vector<int> actions;        // Action per frame
};

// The motion profile: a blend of constant speed and smoothstep. It is
// time-symmetric (Ease(1 - u) = 1 - Ease(u)) and, unlike smoothstep alone,
// already moving at the ends, so the first frame of an action differs from
// the last of the one before it; a causal model need not lag a frame.
inline float Ease(float u) { return 0.4f * u + 0.6f * u * u * (3 - 2 * u); }

// Plans `frames` frames at `fps` of `task` in `scene`. Requires frames >= the
// number of actions of the task's script (at most 9).
PlannedEpisode PlanEpisode(const Scene& scene, int task, int frames, double fps, Rng& rng);

// The number of actions in a task's script.
int ScriptLength(int task);

}  // namespace pn4d::datasets
