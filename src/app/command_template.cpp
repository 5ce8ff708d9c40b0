#include "app/command_template.hpp"

#include <cctype>
#include <cstring>

#include "io/input_error.hpp"

namespace kessel::app {

namespace fs = std::filesystem;

namespace {

// The placeholder that starts at pattern[at], or nullptr.
const char* placeholder_at(const std::string& pattern, std::size_t at) {
  for (const char* key : kCommandPlaceholders)
    if (pattern.compare(at, std::strlen(key), key) == 0) return key;
  return nullptr;
}

// True if a # at pattern[at] starts a comment: at the start of a word, outside quotes.
bool starts_comment(const std::string& pattern, std::size_t at) {
  return at == 0 || std::strchr(" \t\n;&|()<>", pattern[at - 1]) != nullptr;
}

fs::path path_of(const std::string& key, const fs::path& dir) {
  if (key == "{map_model}") return dir / "map_model.json";
  if (key == "{rcrt}") return dir / "rcrt.dat";
  if (key == "{windkessel}") return dir / "windkessel.json";
  if (key == "{results}") return dir / "results.json";
  return dir;  // {dir}
}

enum class Quote { kNone, kSingle, kDouble };
constexpr const char* kQuoteAdvice =
    ": kessel puts each path in single quotes itself; write the placeholder unquoted, e.g. cp out.json {results}";

// The word of a mistyped placeholder at p[at], "{name}" with name in [a-z_]+ and not one of
// kCommandPlaceholders nor a shell ${name}; or "". (Outside quotes only: awk's '{print}' stays.)
std::string unknown_placeholder(const std::string& p, std::size_t at) {
  if (p[at] != '{' || (at > 0 && p[at - 1] == '$') || placeholder_at(p, at) != nullptr) return "";
  std::size_t end = at + 1;
  while (end < p.size() && (std::islower(static_cast<unsigned char>(p[end])) || p[end] == '_')) ++end;
  return end > at + 1 && end < p.size() && p[end] == '}' ? p.substr(at, end + 1 - at) : "";
}

std::string placeholder_list() {
  std::string out;
  for (const char* key : kCommandPlaceholders) {
    if (!out.empty()) out += ' ';
    out += key;
  }
  return out;
}

// The first placeholder inside quotes or after a backslash, or the first unknown one, described
// for the message; or "".
std::string template_problem(const std::string& p) {
  Quote quote = Quote::kNone;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const char ch = p[i];
    if (const char* key = placeholder_at(p, i); key != nullptr && quote != Quote::kNone)
      return std::string(key) + " stands inside " + (quote == Quote::kSingle ? "'...'" : "\"...\"") + kQuoteAdvice;
    if (quote == Quote::kSingle) {
      if (ch == '\'') quote = Quote::kNone;
    } else if (ch == '\\') {
      if (const char* key = placeholder_at(p, i + 1)) return std::string(key) + " stands after a backslash" + kQuoteAdvice;
      ++i;  // the escaped character has no meaning of its own
    } else if (quote == Quote::kDouble) {
      if (ch == '"') quote = Quote::kNone;
    } else if (ch == '\'') {
      quote = Quote::kSingle;
    } else if (ch == '"') {
      quote = Quote::kDouble;
    } else if (ch == '#' && starts_comment(p, i)) {
      while (i + 1 < p.size() && p[i + 1] != '\n') ++i;
    } else if (const std::string word = unknown_placeholder(p, i); !word.empty()) {
      return word + " is not a placeholder (kessel's: " + placeholder_list() + "); quote it, '" + word +
             "', if it is meant literally";
    }
  }
  return "";
}

}  // namespace

void check_command_template(const std::string& pattern, const std::string& file, const std::string& json_path) {
  const std::string problem = template_problem(pattern);
  if (!problem.empty()) throw io::InputError(file, json_path, problem);
}

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return q + "'";
}

std::string expand_command(const std::string& pattern, const fs::path& dir) {
  std::string cmd;
  for (std::size_t at = 0; at < pattern.size();) {
    if (const char* key = placeholder_at(pattern, at)) {
      cmd += shell_quote(fs::absolute(path_of(key, dir)).string());
      at += std::strlen(key);
    } else {
      cmd += pattern[at++];
    }
  }
  return cmd;
}

}  // namespace kessel::app
