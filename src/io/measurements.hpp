#pragma once
// A measurements file of `kessel calibrate` (observations.data): CSV with the header
//   variable,stat,time,value,sigma
// one row per measured value: stat min | max | mean (time empty) or waveform (time = seconds from
// the cycle's start, one row per sample); value and sigma finite numbers. Blank lines and lines
// starting with '#' are skipped; cells are not quoted (variable names hold no commas). Errors
// name the file, the line and the column.
#include <string>
#include <vector>

namespace kessel::io {

struct MeasurementRow {
  int line = 0;  // 1-based line in the file
  std::string variable, stat;
  double time = 0.0;  // NaN when empty
  double value = 0.0, sigma = 0.0;
};

// Throws InputError naming the file and "line N, column c" on any malformed row.
std::vector<MeasurementRow> read_measurements(const std::string& path);

}  // namespace kessel::io
