#include "rl/checkpoint.h"

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace anymorph::rl {

namespace {
constexpr char kMagic[8] = {'A', 'N', 'Y', 'M', 'C', 'K', 'P', 'T'};

std::array<uint32_t, 256> make_crc_table() {
  std::array<uint32_t, 256> t{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[i] = c;
  }
  return t;
}

template <class T>
void append(std::string& out, T v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}
}  // namespace

uint32_t crc32(const void* data, std::size_t n, uint32_t crc) {
  static const std::array<uint32_t, 256> table = make_crc_table();
  const auto* p = static_cast<const unsigned char*>(data);
  crc = ~crc;
  for (std::size_t i = 0; i < n; ++i) crc = table[(crc ^ p[i]) & 0xFF] ^ (crc >> 8);
  return ~crc;
}

const std::string& Checkpoint::get(const std::string& name) const {
  auto it = sections_.find(name);
  if (it == sections_.end())
    throw std::runtime_error("checkpoint " + (path_.empty() ? std::string("(in memory)") : path_) +
                             ": missing section '" + name + "'");
  return it->second;
}

void write_file_atomic(const std::string& path, const std::string& bytes) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) throw std::runtime_error("cannot write " + tmp + ": " + std::strerror(errno));
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      const std::string why = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      throw std::runtime_error("cannot write " + tmp + ": " + why);
    }
    done += std::size_t(w);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot flush " + tmp + ": " + std::strerror(errno));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot rename " + tmp + " to " + path + ": " + std::strerror(errno));
  }
}

void Checkpoint::save(const std::string& path) const {
  std::string out(kMagic, sizeof kMagic);
  append<uint32_t>(out, kCheckpointVersion);
  append<uint32_t>(out, uint32_t(sections_.size()));
  for (const auto& [name, bytes] : sections_) {
    append<uint32_t>(out, uint32_t(name.size()));
    out += name;
    append<uint64_t>(out, bytes.size());
    out += bytes;
  }
  append<uint32_t>(out, crc32(out.data(), out.size()));
  write_file_atomic(path, out);
}

Checkpoint Checkpoint::load(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error("cannot open checkpoint " + path);
  std::ostringstream ss;
  ss << f.rdbuf();
  const std::string data = ss.str();
  auto fail = [&](const std::string& why) {
    return std::runtime_error("checkpoint " + path + ": " + why);
  };
  if (data.size() < sizeof kMagic + 12 || std::memcmp(data.data(), kMagic, sizeof kMagic) != 0)
    throw fail("not an anymorph checkpoint (bad magic)");
  uint32_t stored_crc;
  std::memcpy(&stored_crc, data.data() + data.size() - 4, 4);
  if (crc32(data.data(), data.size() - 4) != stored_crc)
    throw fail("checksum mismatch: the file is corrupt or truncated");
  std::size_t pos = sizeof kMagic;
  const std::size_t end = data.size() - 4;
  auto read = [&](void* dst, std::size_t n) {
    if (n > end - pos) throw fail("truncated section table");
    std::memcpy(dst, data.data() + pos, n);
    pos += n;
  };
  uint32_t version, count;
  read(&version, 4);
  if (version != kCheckpointVersion)
    throw fail("format version " + std::to_string(version) + ", this build reads version " +
               std::to_string(kCheckpointVersion));
  read(&count, 4);
  Checkpoint ck;
  ck.path_ = path;
  for (uint32_t s = 0; s < count; ++s) {
    uint32_t nlen;
    uint64_t size;
    read(&nlen, 4);
    if (nlen > end - pos) throw fail("truncated section name");
    std::string name = data.substr(pos, nlen);
    pos += nlen;
    read(&size, 8);
    if (size > end - pos) throw fail("section '" + name + "' runs past the end of the file");
    ck.sections_[name] = data.substr(pos, size);
    pos += size;
  }
  if (pos != end) throw fail("trailing bytes after the last section");
  return ck;
}

}  // namespace anymorph::rl
