#pragma once
// The pipeline's high-fidelity command template (high_fidelity.command): a /bin/sh command line
// in which {map_model}, {rcrt}, {windkessel}, {results} and {dir} stand for absolute paths in
// the 2-high-fidelity folder. kessel single-quotes each path it puts in, so a placeholder must
// stand outside any quoting of the template's own: inside '…' or "…", or after a backslash, the
// quotes would nest (a path with a space or a quote would break, and inside "…" the quotes
// would become part of the file name). Such a template is refused, and so is an unquoted {word}
// that is no placeholder (a typo would reach the shell as a literal word).
#include <filesystem>
#include <string>

namespace kessel::app {

inline constexpr const char* kCommandPlaceholders[] = {"{map_model}", "{rcrt}", "{windkessel}", "{results}",
                                                       "{dir}"};

// Throws io::InputError(file, json_path) if a placeholder stands inside quotes or after a
// backslash, or an unquoted {word} (lowercase letters and _, not after $) is none. The check
// follows the shell's quoting as far as it matters here: '…' and "…" (with backslash escapes
// inside "…"), backslash escapes outside quotes, and # comments at the start of a word. A placeholder inside "$(…)" counts as quoted: write $(… {results} …) bare.
void check_command_template(const std::string& pattern, const std::string& file, const std::string& json_path);

// The template with every placeholder replaced by the single-quoted absolute path it stands for
// (left to right; a path put in is not searched again).
std::string expand_command(const std::string& pattern, const std::filesystem::path& dir);

// s in single quotes for /bin/sh, a ' inside written as '\''.
std::string shell_quote(const std::string& s);

}  // namespace kessel::app
