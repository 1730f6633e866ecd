#include "datasets/synth4d_classes.h"

namespace pn4d::datasets {

const std::vector<std::string>& Synth4DActionNames() {
  static const std::vector<std::string> names = {"idle",  "reach", "grasp",   "lift",
                                                 "carry", "place", "release", "retract",
                                                 "push",  "pull",  "rotate",  "hold"};
  return names;
}

const std::vector<std::string>& Synth4DTaskNames() {
  static const std::vector<std::string> names = {"pick_and_place", "stack",  "push",
                                                 "pull",           "rotate", "inspect"};
  return names;
}

const std::vector<std::string>& Synth4DPointNames() {
  static const std::vector<std::string> names = {
      "background", "table", "hand", "box", "cylinder", "sphere", "bottle", "mug", "clutter"};
  return names;
}

}  // namespace pn4d::datasets
