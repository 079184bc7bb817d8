#include "policy/io/json.h"

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace anymorph::policy {
namespace {

class JsonParser {
 public:
  JsonParser(std::string_view text, const std::string& source, const std::string& what_failed)
      : s_(text.data()), n_(text.size()), source_(source), what_failed_(what_failed) {}
  Json parse() {
    Json v = value(0);
    ws();
    if (i_ != n_) fail("trailing characters after the top-level value");
    return v;
  }

 private:
  [[noreturn]] void fail(const std::string& why) const {
    throw std::runtime_error(source_ + ": " + what_failed_ + " at byte " + std::to_string(i_) +
                             ": " + why);
  }
  void ws() {
    while (i_ < n_ && (s_[i_] == ' ' || s_[i_] == '\n' || s_[i_] == '\t' || s_[i_] == '\r')) ++i_;
  }
  char peek() {
    ws();
    if (i_ >= n_) fail("unexpected end of input");
    return s_[i_];
  }
  void expect(char c) {
    if (peek() != c) fail(std::string("expected '") + c + "'");
    ++i_;
  }
  void utf8(std::string& out, unsigned cp) {
    if (cp < 0x80) {
      out += static_cast<char>(cp);
    } else if (cp < 0x800) {
      out += static_cast<char>(0xC0 | (cp >> 6));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    } else {
      out += static_cast<char>(0xE0 | (cp >> 12));
      out += static_cast<char>(0x80 | ((cp >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (cp & 0x3F));
    }
  }
  unsigned hex4() {
    if (i_ + 4 > n_) fail("short \\u escape");
    unsigned cp = 0;
    for (int k = 0; k < 4; ++k) {
      const char h = s_[i_++];
      cp <<= 4;
      if (h >= '0' && h <= '9')
        cp |= h - '0';
      else if (h >= 'a' && h <= 'f')
        cp |= h - 'a' + 10;
      else if (h >= 'A' && h <= 'F')
        cp |= h - 'A' + 10;
      else
        fail("bad \\u escape");
    }
    return cp;
  }
  std::string string() {
    expect('"');
    std::string out;
    while (true) {
      if (i_ >= n_) fail("unterminated string");
      const char c = s_[i_++];
      if (c == '"') return out;
      if (c != '\\') {
        out += c;
        continue;
      }
      if (i_ >= n_) fail("unterminated escape");
      switch (const char e = s_[i_++]) {
        case '"':
        case '\\':
        case '/':
          out += e;
          break;
        case 'n':
          out += '\n';
          break;
        case 't':
          out += '\t';
          break;
        case 'r':
          out += '\r';
          break;
        case 'b':
          out += '\b';
          break;
        case 'f':
          out += '\f';
          break;
        case 'u':
          utf8(out, hex4());
          break;
        default:
          fail("bad escape");
      }
    }
  }
  bool literal(const char* lit) {
    const std::size_t L = std::strlen(lit);
    if (i_ + L > n_ || std::memcmp(s_ + i_, lit, L) != 0) return false;
    i_ += L;
    return true;
  }
  Json value(int depth) {
    if (depth > 16) fail("nesting too deep");
    Json v;
    const char c = peek();
    if (c == '{') {
      v.type = Json::Object;
      ++i_;
      if (peek() == '}') {
        ++i_;
        return v;
      }
      while (true) {
        std::string k = string();
        expect(':');
        v.members.emplace_back(std::move(k), value(depth + 1));
        if (peek() == ',') {
          ++i_;
          continue;
        }
        expect('}');
        return v;
      }
    }
    if (c == '[') {
      v.type = Json::Array;
      ++i_;
      if (peek() == ']') {
        ++i_;
        return v;
      }
      while (true) {
        v.items.push_back(value(depth + 1));
        if (peek() == ',') {
          ++i_;
          continue;
        }
        expect(']');
        return v;
      }
    }
    if (c == '"') {
      v.type = Json::String;
      v.str = string();
      return v;
    }
    for (const char* lit : {"nan", "inf", "-inf"}) {  // printf's non-finite numbers
      if (literal(lit)) {
        v.type = Json::Number;
        v.str = lit;
        return v;
      }
    }
    if (c == '-' || (c >= '0' && c <= '9')) {
      v.type = Json::Number;
      const std::size_t b = i_;
      while (i_ < n_ && (std::strchr("+-.eE", s_[i_]) || (s_[i_] >= '0' && s_[i_] <= '9'))) ++i_;
      v.str.assign(s_ + b, i_ - b);
      return v;
    }
    for (const char* lit : {"true", "false", "null"}) {
      if (literal(lit)) {
        v.type = lit[0] == 'n' ? Json::Null : Json::Bool;
        v.str = lit;
        return v;
      }
    }
    fail("unexpected character");
  }

  const char* s_;
  std::size_t n_, i_ = 0;
  const std::string& source_;
  const std::string& what_failed_;
};

}  // namespace

const Json* Json::find(std::string_view key) const {
  for (const auto& [k, v] : members)
    if (k == key) return &v;
  return nullptr;
}

Json parse_json(std::string_view text, const std::string& source, const std::string& what_failed) {
  return JsonParser(text, source, what_failed).parse();
}

Json read_json_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("cannot read " + path);
  std::stringstream ss;
  ss << f.rdbuf();
  return parse_json(ss.str(), path);
}

double json_number(const Json& v, const std::string& source, const std::string& what) {
  char* stop = nullptr;
  const double x = v.type == Json::Number ? std::strtod(v.str.c_str(), &stop) : 0;
  if (v.type != Json::Number || stop != v.str.c_str() + v.str.size())
    throw std::runtime_error(source + ": " + what + " is not a number ('" + v.str + "')");
  return x;
}

}  // namespace anymorph::policy
