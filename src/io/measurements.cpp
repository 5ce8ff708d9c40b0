#include "io/measurements.hpp"

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "io/csv_output.hpp"
#include "io/input_error.hpp"

namespace kessel::io {

namespace {

constexpr const char* kHeader = "variable,stat,time,value,sigma";
constexpr std::size_t kMaxRows = 1000000;  // far beyond any measured waveform set

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

std::string trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  return s.substr(a, s.find_last_not_of(" \t\r") - a + 1);
}

// A decimal number as JSON or a spreadsheet writes it (an optional sign, digits, a fraction, an
// exponent), whatever the C locale; hexadecimal, inf, nan and magnitudes beyond 1.8e308 refused,
// one below the smallest double read as 0 (as strtod does).
double parse_number(const std::string& text, const std::string& file, const std::string& where) {
  const bool plus = !text.empty() && text[0] == '+';
  const char* first = text.data() + (plus ? 1 : 0);
  const char* last = text.data() + text.size();
  double v = 0.0;
  auto [end, ec] = std::from_chars(first, last, v, std::chars_format::general);
  if (ec == std::errc::result_out_of_range && end == last && std::fabs(std::strtod(first, nullptr)) < 1.0) {
    v = 0.0;  // underflow
    ec = std::errc();
  }
  if (text.empty() || (plus && first != last && *first == '-') || ec != std::errc() || end != last ||
      !std::isfinite(v))
    throw InputError(file, where, "must be a finite decimal number, got '" + text + "'");
  return v;
}

MeasurementRow parse_row(const std::vector<std::string>& cells, int line, const std::string& file) {
  const std::string at = "line " + std::to_string(line);
  if (cells.size() != 5)
    throw InputError(
        file, at,
        "needs 5 columns (" + std::string(kHeader) + "), got " + std::to_string(cells.size()));
  MeasurementRow row;
  row.line = line;
  row.variable = cells[0];
  row.stat = cells[1];
  if (row.variable.empty()) throw InputError(file, at + ", column variable", "is empty");
  row.time = cells[2].empty() ? NAN : parse_number(cells[2], file, at + ", column time");
  row.value = parse_number(cells[3], file, at + ", column value");
  row.sigma = parse_number(cells[4], file, at + ", column sigma");
  return row;
}

}  // namespace

std::vector<MeasurementRow> read_measurements(const std::string& path) {
  check_input_file(path);
  std::ifstream in(path);
  if (!in) throw InputError(path, "", "cannot open the measurements file");
  std::string line;
  int number = 0;
  std::vector<MeasurementRow> rows;
  bool header = false;
  while (std::getline(in, line)) {
    ++number;
    if (number == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0)
      line.erase(0, 3);  // a UTF-8 byte-order mark
    line = trim(line);
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells = split(line);
    for (auto& c : cells) c = trim(c);
    if (!header) {
      std::string joined;
      for (const auto& c : cells) joined += (joined.empty() ? "" : ",") + c;
      if (joined != kHeader)
        throw InputError(path, "line " + std::to_string(number),
                         std::string("the header must be ") + kHeader);
      header = true;
      continue;
    }
    if (rows.size() >= kMaxRows)
      throw InputError(path, "line " + std::to_string(number), "more than 10^6 rows");
    rows.push_back(parse_row(cells, number, path));
  }
  if (!header) throw InputError(path, "", std::string("empty; the header must be ") + kHeader);
  if (rows.empty()) throw InputError(path, "", "holds no measurements");
  return rows;
}

}  // namespace kessel::io
