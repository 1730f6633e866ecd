#include "train/run_log.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace pn4d::train {

Status RunLog::Open(const std::string& dir, const std::vector<std::string>& columns, bool resume,
                    int first_epoch, RunLog* log) {
  log->dir_ = dir;
  log->path_ = dir + "/log.csv";
  log->columns_ = columns;
  std::vector<std::string> kept;
  if (resume) {
    // Keep the header and rows of finished epochs before first_epoch.
    std::ifstream in(log->path_);
    std::string line;
    bool header = true;
    while (std::getline(in, line)) {
      if (header) {
        header = false;
        continue;
      }
      if (std::atoi(line.c_str()) < first_epoch) kept.push_back(line);
    }
  }
  std::ofstream out(log->path_, std::ios::trunc);
  if (!out) return Status::IoError("cannot write '" + log->path_ + "'");
  for (size_t i = 0; i < columns.size(); ++i) out << (i ? "," : "") << columns[i];
  out << "\n";
  for (const auto& l : kept) out << l << "\n";
  return Status::Ok();
}

Status RunLog::Append(const std::vector<double>& row) {
  std::ofstream out(path_, std::ios::app);
  if (!out) return Status::IoError("cannot append to '" + path_ + "'");
  for (size_t i = 0; i < row.size(); ++i) {
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%.6g", row[i]);
    out << (i ? "," : "") << buf;
  }
  out << "\n";
  return Status::Ok();
}

Status RunLog::Plot(const std::string& metric) const {
  auto col = [&](const std::string& name) {
    auto it = std::find(columns_.begin(), columns_.end(), name);
    return it == columns_.end() ? 0 : static_cast<int>(it - columns_.begin()) + 1;
  };
  const int epoch = col("epoch"), loss = col("train_loss"), val_loss = col("val_loss"),
            m = col(metric);
  std::ostringstream gp;
  gp << "set datafile separator ','\nset terminal png size 800,480 noenhanced\nset grid\n"
     << "set xlabel 'epoch'\n";
  gp << "set output '" << dir_ << "/loss.png'\nset ylabel 'loss'\nplot '" << path_
     << "' every ::1 using " << epoch << ":" << loss << " with linespoints title 'train'";
  if (val_loss) {
    gp << ", '" << path_ << "' every ::1 using " << epoch << ":" << val_loss
       << " with linespoints title 'validation'";
  }
  gp << "\n";
  if (m) {
    gp << "set output '" << dir_ << "/metric.png'\nset ylabel '" << metric << "'\nplot '" << path_
       << "' every ::1 using " << epoch << ":" << m << " with linespoints title 'validation "
       << metric << "'\n";
  }
  const std::string script = dir_ + "/plot.gp";
  {
    std::ofstream out(script);
    out << gp.str();
  }
  const std::string cmd = "gnuplot '" + script + "' >/dev/null 2>&1";
  if (std::system(cmd.c_str()) != 0) {
    return Status::Unsupported("gnuplot failed or is not installed; curves not drawn (" + script +
                               ")");
  }
  return Status::Ok();
}

}  // namespace pn4d::train
