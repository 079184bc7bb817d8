// Checkpoint container: named binary sections, a format version and a CRC-32 over everything,
// written atomically (temporary file, fsync, rename) so a killed run never leaves a torn file.
#pragma once

#include <cstdint>
#include <map>
#include <string>

namespace anymorph::rl {

inline constexpr uint32_t kCheckpointVersion = 1;

class Checkpoint {
 public:
  void put(const std::string& name, std::string bytes) { sections_[name] = std::move(bytes); }
  bool has(const std::string& name) const { return sections_.count(name) != 0; }
  // Throws, naming the file and the missing section.
  const std::string& get(const std::string& name) const;

  // Serialises and writes `path` atomically.
  void save(const std::string& path) const;
  // Reads and verifies magic, version and checksum; any mismatch or truncation throws an error
  // that names the file and what is wrong.
  static Checkpoint load(const std::string& path);

  const std::map<std::string, std::string>& sections() const { return sections_; }

 private:
  std::string path_;  // where it was loaded from, for error messages
  std::map<std::string, std::string> sections_;
};

uint32_t crc32(const void* data, std::size_t n, uint32_t crc = 0);

// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
void write_file_atomic(const std::string& path, const std::string& bytes);

}  // namespace anymorph::rl
