// A small JSON reader: objects (members in file order), arrays, strings (with \u escapes),
// numbers (kept as their text), true, false and null, depth-limited. It reads the headers of
// safetensors files (io/safetensors.cpp) and the evaluation files `anymorph eval` writes
// (rl/plots_data.cpp). Every error names the source and the byte where parsing stopped.
#pragma once
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace anymorph::policy {

struct Json {
  enum Type { Null, Bool, Number, String, Array, Object } type = Null;
  std::string str;                                    // String, or the Number's text
  std::vector<Json> items;                            // Array
  std::vector<std::pair<std::string, Json>> members;  // Object, in file order
  // The first member named `key`, or nullptr (also when this is not an object).
  const Json* find(std::string_view key) const;
};

// Parses one JSON value filling all of `text`. Errors throw std::runtime_error
// "<source>: <what_failed> at byte <i>: <why>", e.g. what_failed = "corrupt safetensors header".
// Numbers are scanned as JSON's characters, and nan, inf and -inf (as printf writes them) are
// read as numbers too.
Json parse_json(std::string_view text, const std::string& source,
                const std::string& what_failed = "invalid JSON");
// The file's text parsed; throws "cannot read <path>" when it cannot be opened.
Json read_json_file(const std::string& path);

// A Number's value (strtod of its text); throws "<source>: <what> is not a number" otherwise.
double json_number(const Json& v, const std::string& source, const std::string& what);

}  // namespace anymorph::policy
