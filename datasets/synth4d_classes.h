// The label sets of Synth4D: per-frame actions, per-episode tasks and
// per-point semantic classes, as enums (for code) and name lists (for files
// and reports). The lists are constants; reading them is thread-safe.
#pragma once

#include <string>
#include <vector>

namespace pn4d::datasets {

// Per-frame action labels. The mirrored pairs (reach/retract, grasp/release,
// lift/place, push/pull) look the same in a single frame and differ only in
// the direction of motion.
enum Action : int {
  kIdle = 0,
  kReach,
  kGrasp,
  kLift,
  kCarry,
  kPlace,
  kRelease,
  kRetract,
  kPush,
  kPull,
  kRotate,
  kHold,
  kNumActions
};

// Per-episode task labels (the clip label).
enum Task : int {
  kPickAndPlace = 0,  // idle reach grasp lift carry place release retract idle
  kStack,             // as pick-and-place, onto another object
  kPushTask,          // idle reach push retract idle
  kPullTask,          // idle reach pull retract idle
  kRotateTask,        // idle reach grasp rotate release retract idle (object stays on the table)
  kInspect,           // idle reach grasp lift hold place release retract idle (put back in place)
  kNumTasks
};

// Per-point semantic labels. Each object shape has its own class.
enum PointClass : int {
  kBackground = 0,  // floor, walls, anything behind the table
  kTable,
  kHand,
  kBox,
  kCylinder,
  kSphere,
  kBottle,
  kMug,
  kClutter,  // objects on the table that are never touched
  kNumPointClasses
};

const std::vector<std::string>& Synth4DActionNames();  // kNumActions names, by enum value
const std::vector<std::string>& Synth4DTaskNames();    // kNumTasks names
const std::vector<std::string>& Synth4DPointNames();   // kNumPointClasses names

}  // namespace pn4d::datasets
