// pn4d view: a picture of an episode, so a person can see what a dataset
// holds. One panel per action segment (its middle frame, up to --panels),
// points coloured by semantic label (or by height when the file has none),
// each panel captioned with its frame index and action label. Rendering is
// gnuplot's (pngcairo), driven through a pipe.
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "cli/commands.h"
#include "datasets/hoi4d_h5.h"
#include "datasets/metrics.h"

namespace pn4d::cli {
namespace {

namespace fs = std::filesystem;

struct ViewArgs {
  std::vector<std::string> data;
  int64_t episode = 0;
  std::string out;
  int panels = 9;
  int width = 1800;
  int height = 1200;
};

// Distinct colours for the label classes, in Synth4D's order (background,
// table, hand, five object shapes, clutter); further classes cycle.
const char* kColours[] = {"#9a9a9a", "#a0744b", "#e6194b", "#4363d8", "#3cb44b",
                          "#42d4f4", "#f032e6", "#f58231", "#bfa600", "#911eb4"};
constexpr int kNumColours = sizeof(kColours) / sizeof(kColours[0]);

// A gnuplot single-quoted string: a quote is written twice.
std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    out += c;
    if (c == '\'') out += '\'';
  }
  return out + "'";
}

std::string Name(const std::vector<std::string>& names, int label) {
  if (label >= 0 && label < static_cast<int>(names.size())) return names[label];
  return "class " + std::to_string(label);
}

// The frames to show: the middle of each segment, thinned evenly to `panels`.
std::vector<int> PickFrames(const datasets::Episode& e, int panels) {
  std::vector<int> middles;
  for (const datasets::Segment& s : datasets::Segments(e.action_labels)) {
    middles.push_back(static_cast<int>((s.start + s.end - 1) / 2));
  }
  if (static_cast<int>(middles.size()) <= panels) return middles;
  std::vector<int> out;
  for (int i = 0; i < panels; ++i) {
    out.push_back(middles[static_cast<size_t>(i) * (middles.size() - 1) / (panels - 1)]);
  }
  return out;
}

int Run(const ViewArgs& a) {
  std::unique_ptr<datasets::Hoi4dReader> reader;
  Status s = datasets::Hoi4dReader::Open(a.data, &reader);
  if (!s.ok()) {
    std::cerr << "pn4d view: " << s.ToString() << "\n";
    return 1;
  }
  if (a.episode < 0 || a.episode >= reader->num_episodes()) {
    std::cerr << "pn4d view: --episode " << a.episode << " out of range, the data has "
              << reader->num_episodes() << " episodes\n";
    return 2;
  }
  datasets::Episode e;
  s = reader->Read(a.episode, &e);
  if (!s.ok()) {
    std::cerr << "pn4d view: " << s.ToString() << "\n";
    return 1;
  }
  const datasets::ClassNames& names = reader->classes();
  const std::vector<int> frames = PickFrames(e, std::max(1, a.panels));

  char dir_template[] = "/tmp/pn4d-view-XXXXXX";
  if (mkdtemp(dir_template) == nullptr) {
    std::cerr << "pn4d view: cannot create a temporary directory\n";
    return 1;
  }
  const fs::path dir(dir_template);
  // Axis ranges shared by every panel, from all shown points.
  Eigen::RowVector3f lo = e.frames[frames[0]].colwise().minCoeff();
  Eigen::RowVector3f hi = e.frames[frames[0]].colwise().maxCoeff();
  for (int f : frames) {
    const std::string path = (dir / ("frame" + std::to_string(f) + ".dat")).string();
    std::ofstream out(path);
    const PointCloud& p = e.frames[f];
    lo = lo.cwiseMin(p.colwise().minCoeff());
    hi = hi.cwiseMax(p.colwise().maxCoeff());
    for (Eigen::Index i = 0; i < p.rows(); ++i) {
      const int label = e.has_point_labels() ? e.point_labels[f][i] : 0;
      out << p(i, 0) << ' ' << p(i, 1) << ' ' << p(i, 2) << ' ' << label << '\n';
    }
  }

  std::ostringstream gp;
  // noenhanced: names such as pick_and_place must not turn into subscripts.
  gp << "set terminal pngcairo noenhanced size " << a.width << "," << a.height
     << " font 'sans,10'\n";
  gp << "set output " << Quote(a.out) << "\n";
  const int cols = frames.size() <= 4 ? 2 : 3;
  const int rows = static_cast<int>((frames.size() + cols - 1) / cols);
  std::string title = "episode " + std::to_string(a.episode);
  if (e.clip_label >= 0) title += "  |  task: " + Name(names.clip, e.clip_label);
  gp << "set multiplot layout " << rows << "," << cols << " title " << Quote(title)
     << " font 'sans,14' margins 0.02,0.98,0.07,0.93 spacing 0.02,0.05\n";
  gp << "set view 50,20\nset view equal xyz\nset ticslevel 0\nunset key\nset border 0\nunset "
        "tics\n";
  gp << "set xrange [" << lo.x() << ":" << hi.x() << "]\nset yrange [" << lo.y() << ":" << hi.y()
     << "]\nset zrange [" << lo.z() << ":" << hi.z() << "]\n";
  if (e.has_point_labels()) {
    // One colour per class, by label value.
    const int classes = std::max(reader->num_point_classes(), 1);
    gp << "set cbrange [-0.5:" << classes - 0.5 << "]\nset palette maxcolors " << classes
       << "\nset palette defined (";
    for (int c = 0; c < classes; ++c) {
      gp << (c ? ", " : "") << c << " '" << kColours[c % kNumColours] << "'";
    }
    gp << ")\nunset colorbox\n";
  } else {
    gp << "set palette rgbformulae 33,13,10\nunset colorbox\n";
  }
  for (int f : frames) {
    gp << "set title "
       << Quote("frame " + std::to_string(f) + ": " + Name(names.action, e.action_labels[f]))
       << " font 'sans,12'\n";
    const std::string path = (dir / ("frame" + std::to_string(f) + ".dat")).string();
    gp << "splot " << Quote(path) << " using 1:2:3:" << (e.has_point_labels() ? "4" : "3")
       << " with points pt 7 ps 0.5 lc palette\n";
  }
  if (e.has_point_labels()) {
    // The legend: the class names in their colours, in the strip the layout
    // left free at the bottom, drawn with an empty 2-D plot.
    gp << "set origin 0,0\nset size 1,1\nunset title\nunset border\nunset tics\n";
    gp << "set xrange [0:1]\nset yrange [0:1]\n";
    const int classes = reader->num_point_classes();
    for (int c = 0; c < classes; ++c) {
      gp << "set label " << c + 1 << " " << Quote(Name(names.point, c)) << " at screen "
         << 0.03 + 0.94 * c / classes << ",0.025 tc rgb '" << kColours[c % kNumColours]
         << "' font 'sans,13'\n";
    }
    gp << "plot -1 notitle\n";
  }
  gp << "unset multiplot\n";

  FILE* pipe = popen("gnuplot 2>&1", "w");
  if (pipe == nullptr) {
    std::cerr << "pn4d view: cannot run gnuplot (install gnuplot-nox)\n";
    fs::remove_all(dir);
    return 1;
  }
  const std::string script = gp.str();
  std::fwrite(script.data(), 1, script.size(), pipe);
  const int status = pclose(pipe);
  fs::remove_all(dir);
  if (status != 0) {
    std::cerr << "pn4d view: gnuplot failed (exit status " << status << ") writing " << a.out
              << "\n";
    return 1;
  }
  std::cerr << "pn4d view: wrote " << a.out << " (" << frames.size() << " frames of episode "
            << a.episode << ")\n";
  return 0;
}

const Registration kRegistration([](CLI::App& app) {
  auto args = std::make_shared<ViewArgs>();
  CLI::App* cmd =
      app.add_subcommand("view", "Render frames of an episode of an HDF5 dataset to a PNG");
  cmd->add_option("--data", args->data, "HDF5 file(s), read as one split")->required();
  cmd->add_option("--episode", args->episode, "Episode index in the split")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--out", args->out, "Output PNG")->required();
  cmd->add_option("--panels", args->panels, "At most this many frames (one per action segment)")
      ->check(CLI::Range(1, 24));
  cmd->add_option("--width", args->width, "Image width in pixels")->check(CLI::Range(200, 8000));
  cmd->add_option("--height", args->height, "Image height in pixels")->check(CLI::Range(200, 8000));
  cmd->callback([args] { SetExitCode(Run(*args)); });
});

}  // namespace
}  // namespace pn4d::cli
