#include "policy/io/safetensors.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>
#include <stdexcept>

#include "policy/io/json.h"
#include "policy/models/network.h"
#include "policy/nn/features.h"

namespace anymorph::policy {

static_assert(std::endian::native == std::endian::little, "safetensors I/O assumes little endian");

namespace {

std::size_t dtype_size(DType t) {
  return t == DType::F32 ? 4 : 8;
}

// A non-negative integer that fits in int64 and size_t, or throw.
uint64_t as_index(const Json& v, const std::string& path, const std::string& where) {
  bool ok = v.type == Json::Number && !v.str.empty() && v.str.size() <= 18;
  for (char c : v.str) ok = ok && c >= '0' && c <= '9';
  if (!ok)
    throw std::runtime_error(path + ": tensor '" + where +
                             "' must be a non-negative integer, got '" + v.str + "'");
  return std::stoull(v.str);
}

}  // namespace

const char* dtype_name(DType t) {
  switch (t) {
    case DType::F32:
      return "F32";
    case DType::F64:
      return "F64";
    case DType::I64:
      return "I64";
  }
  return "?";
}

std::size_t StTensor::numel() const {
  std::size_t n = 1;
  for (int64_t s : shape) n *= static_cast<std::size_t>(s);
  return n;
}

template <class T>
std::vector<T> StTensor::values() const {
  const std::size_t n = numel();
  std::vector<T> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (dtype == DType::F32) {
      float f;
      std::memcpy(&f, bytes.data() + 4 * i, 4);
      out[i] = static_cast<T>(f);
    } else if (dtype == DType::F64) {
      double f;
      std::memcpy(&f, bytes.data() + 8 * i, 8);
      out[i] = static_cast<T>(f);
    } else {
      int64_t f;
      std::memcpy(&f, bytes.data() + 8 * i, 8);
      out[i] = static_cast<T>(f);
    }
  }
  return out;
}
template std::vector<float> StTensor::values<float>() const;
template std::vector<double> StTensor::values<double>() const;
template std::vector<int64_t> StTensor::values<int64_t>() const;

const StTensor* SafeTensors::find(const std::string& name) const {
  for (const auto& t : tensors)
    if (t.name == name) return &t;
  return nullptr;
}

const StTensor& SafeTensors::at(const std::string& name, const std::string& what) const {
  const StTensor* t = find(name);
  if (!t) throw std::runtime_error(what + ": no tensor named '" + name + "'");
  return *t;
}

template <class T>
void SafeTensors::add(std::string name, DType dtype, std::vector<int64_t> shape, const T* data) {
  StTensor t;
  t.name = std::move(name);
  t.dtype = dtype;
  t.shape = std::move(shape);
  const std::size_t n = t.numel();
  t.bytes.resize(n * dtype_size(dtype));
  for (std::size_t i = 0; i < n; ++i) {
    if (dtype == DType::F32) {
      const float f = static_cast<float>(data[i]);
      std::memcpy(t.bytes.data() + 4 * i, &f, 4);
    } else if (dtype == DType::F64) {
      const double f = static_cast<double>(data[i]);
      std::memcpy(t.bytes.data() + 8 * i, &f, 8);
    } else {
      const int64_t f = static_cast<int64_t>(data[i]);
      std::memcpy(t.bytes.data() + 8 * i, &f, 8);
    }
  }
  tensors.push_back(std::move(t));
}
template void SafeTensors::add<float>(std::string, DType, std::vector<int64_t>, const float*);
template void SafeTensors::add<double>(std::string, DType, std::vector<int64_t>, const double*);
template void SafeTensors::add<int64_t>(std::string, DType, std::vector<int64_t>, const int64_t*);

SafeTensors parse_safetensors(const std::vector<unsigned char>& file, const std::string& path) {
  if (file.size() < 8)
    throw std::runtime_error(path + ": not a safetensors file (" + std::to_string(file.size()) +
                             " bytes, shorter than the 8-byte header length)");
  uint64_t hlen = 0;
  std::memcpy(&hlen, file.data(), 8);
  if (hlen > file.size() - 8)
    throw std::runtime_error(path + ": header length " + std::to_string(hlen) +
                             " exceeds the file size " + std::to_string(file.size()) +
                             " (truncated or not a safetensors file)");
  const char* h = reinterpret_cast<const char*>(file.data() + 8);
  Json root = parse_json(std::string_view(h, hlen), path, "corrupt safetensors header");
  if (root.type != Json::Object) throw std::runtime_error(path + ": header is not a JSON object");
  const std::size_t data0 = 8 + hlen, data_size = file.size() - data0;
  SafeTensors st;
  for (const auto& [name, v] : root.members) {
    if (name == "__metadata__") {
      if (v.type != Json::Object)
        throw std::runtime_error(path + ": __metadata__ is not an object");
      for (const auto& [k, mv] : v.members) {
        if (mv.type != Json::String)
          throw std::runtime_error(path + ": __metadata__ value of '" + k + "' is not a string");
        st.metadata[k] = mv.str;
      }
      continue;
    }
    if (v.type != Json::Object)
      throw std::runtime_error(path + ": tensor '" + name + "' entry is not an object");
    const Json *dt = nullptr, *shape = nullptr, *offs = nullptr;
    for (const auto& [k, fv] : v.members) {
      if (k == "dtype")
        dt = &fv;
      else if (k == "shape")
        shape = &fv;
      else if (k == "data_offsets")
        offs = &fv;
    }
    if (!dt || !shape || !offs)
      throw std::runtime_error(path + ": tensor '" + name +
                               "' lacks one of dtype, shape, data_offsets");
    StTensor t;
    t.name = name;
    if (dt->type == Json::String && dt->str == "F32")
      t.dtype = DType::F32;
    else if (dt->type == Json::String && dt->str == "F64")
      t.dtype = DType::F64;
    else if (dt->type == Json::String && dt->str == "I64")
      t.dtype = DType::I64;
    else
      throw std::runtime_error(path + ": tensor '" + name + "' has unsupported dtype '" + dt->str +
                               "' (F32, F64, I64 are read)");
    if (shape->type != Json::Array || shape->items.size() > 8)
      throw std::runtime_error(path + ": tensor '" + name + "' shape is not an array of <= 8 dims");
    uint64_t numel = 1;
    for (const Json& s : shape->items) {
      const uint64_t dim = as_index(s, path, name + ".shape");
      if (dim != 0 && numel > (uint64_t{1} << 40) / dim)
        throw std::runtime_error(path + ": tensor '" + name + "' shape is too large");
      numel *= dim;
      t.shape.push_back(static_cast<int64_t>(dim));
    }
    if (offs->type != Json::Array || offs->items.size() != 2)
      throw std::runtime_error(path + ": tensor '" + name + "' data_offsets is not [begin, end]");
    const uint64_t b = as_index(offs->items[0], path, name + ".data_offsets");
    const uint64_t e = as_index(offs->items[1], path, name + ".data_offsets");
    if (b > e || e > data_size)
      throw std::runtime_error(path + ": tensor '" + name + "' data_offsets [" + std::to_string(b) +
                               ", " + std::to_string(e) + "] outside the " +
                               std::to_string(data_size) + "-byte data section (truncated file?)");
    if (e - b != numel * dtype_size(t.dtype))
      throw std::runtime_error(path + ": tensor '" + name + "' has " + std::to_string(e - b) +
                               " bytes but shape " + shape_string(t.shape) + " of " +
                               dtype_name(t.dtype) + " needs " +
                               std::to_string(numel * dtype_size(t.dtype)));
    t.bytes.assign(file.begin() + static_cast<std::ptrdiff_t>(data0 + b),
                   file.begin() + static_cast<std::ptrdiff_t>(data0 + e));
    st.tensors.push_back(std::move(t));
  }
  return st;
}

SafeTensors read_safetensors(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path + ": cannot open");
  std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(f)),
                                   std::istreambuf_iterator<char>());
  if (f.bad()) throw std::runtime_error(path + ": read error");
  return parse_safetensors(bytes, path);
}

namespace {
std::string json_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '"' || c == '\\') o += '\\';
    if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      o += buf;
    } else {
      o += c;
    }
  }
  return o;
}
}  // namespace

void write_safetensors(const std::string& path, const SafeTensors& st) {
  std::ostringstream h;
  h << "{";
  std::size_t off = 0;
  bool first = true;
  for (const auto& t : st.tensors) {
    h << (first ? "" : ", ") << "\"" << json_escape(t.name) << "\": {\"dtype\": \""
      << dtype_name(t.dtype) << "\", \"shape\": [";
    for (std::size_t i = 0; i < t.shape.size(); ++i) h << (i ? ", " : "") << t.shape[i];
    h << "], \"data_offsets\": [" << off << ", " << off + t.bytes.size() << "]}";
    off += t.bytes.size();
    first = false;
  }
  if (!st.metadata.empty()) {
    h << (first ? "" : ", ") << "\"__metadata__\": {";
    bool f2 = true;
    for (const auto& [k, v] : st.metadata) {
      h << (f2 ? "" : ", ") << "\"" << json_escape(k) << "\": \"" << json_escape(v) << "\"";
      f2 = false;
    }
    h << "}";
  }
  h << "}";
  std::string hs = h.str();
  hs.append((8 - hs.size() % 8) % 8, ' ');
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw std::runtime_error(path + ": cannot open for writing");
  const uint64_t n = hs.size();
  f.write(reinterpret_cast<const char*>(&n), 8);
  f.write(hs.data(), static_cast<std::streamsize>(hs.size()));
  for (const auto& t : st.tensors)
    f.write(reinterpret_cast<const char*>(t.bytes.data()),
            static_cast<std::streamsize>(t.bytes.size()));
  if (!f) throw std::runtime_error(path + ": write failed");
}

template <class T>
SafeTensors model_safetensors(const Model<T>& model, DType dtype) {
  if (dtype == DType::I64) throw std::invalid_argument("save_model: weights are F32 or F64");
  SafeTensors st;
  st.metadata = {{"kind", kind_name(model.kind())}};
  write_config_metadata(model.config(), st.metadata);
  // The actor has no action features: act_k_max is the critic's alone.
  if (model.kind() == Kind::Actor) st.metadata.erase("act_k_max");
  // A file without the key means the paper's observation frequencies, so such files keep the
  // bytes they had before the key existed.
  if (model.config().obs_k_max == kPhiMaxFrequency) st.metadata.erase("obs_k_max");
  for (const TensorSpec& s : model.tensors().specs())
    st.add(s.name, dtype, s.shape, model.params().data() + s.offset);
  return st;
}
template SafeTensors model_safetensors<float>(const Model<float>&, DType);
template SafeTensors model_safetensors<double>(const Model<double>&, DType);

template <class T>
void save_model(const std::string& path, const Model<T>& model, DType dtype) {
  write_safetensors(path, model_safetensors(model, dtype));
}
template void save_model<float>(const std::string&, const Model<float>&, DType);
template void save_model<double>(const std::string&, const Model<double>&, DType);

std::pair<ModelConfig, Kind> checkpoint_config(const SafeTensors& st, const std::string& path) {
  const auto& md = st.metadata;
  auto shape_of = [&](const std::string& name) -> const std::vector<int64_t>& {
    const StTensor* t = st.find(name);
    if (!t) throw std::runtime_error(path + ": no tensor '" + name + "' to infer the model size");
    return t->shape;
  };
  const auto& eo = shape_of("obs_embedding.weight");
  const auto& ea = shape_of("act_embedding.weight");
  const auto& po = shape_of("obs_proj.weight");
  const auto& pa = shape_of("act_proj.weight");
  const auto& l1 = shape_of("transformer.encoder.layers.0.linear1.weight");
  if (eo.size() != 2 || ea.size() != 2 || po.size() != 2 || pa.size() != 2 || l1.size() != 2)
    throw std::runtime_error(path + ": embedding/projection tensors must be matrices");
  // Sizes a file's metadata leaves out are read off the tensors' shapes.
  ModelConfig c;
  c.layers = 0;
  while (st.find("transformer.encoder.layers." + std::to_string(c.layers) + ".linear1.weight"))
    ++c.layers;
  c.V_obs = static_cast<int>(eo[0]);
  c.V_act = static_cast<int>(ea[0]);
  c.D = static_cast<int>(eo[1]);
  c.M = static_cast<int>(po[1] - eo[1]);
  c.d_model = static_cast<int>(po[0]);
  c.heads = 2;
  c.ff = static_cast<int>(l1[0]);
  c.act_k_max = kPhiMaxFrequency;
  c = read_config_metadata(md, path, c, /*ints_required=*/false);
  Kind kind = pa[1] > ea[1] ? Kind::Critic : Kind::Actor;
  if (auto it = md.find("kind"); it != md.end()) {
    if (it->second == "actor")
      kind = Kind::Actor;
    else if (it->second == "critic")
      kind = Kind::Critic;
    else
      throw std::runtime_error(path + ": __metadata__ 'kind' = '" + it->second +
                               "' (expected actor or critic)");
  }
  try {
    c.validate();
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
  return {c, kind};
}

template <class T>
void load_tensors(const SafeTensors& st, const std::string& path, const TensorList& tensors,
                  std::span<T> params, const std::string& model_name) {
  std::string problems;
  auto problem = [&](const std::string& p) { problems += "\n  " + p; };
  for (const TensorSpec& s : tensors.specs()) {
    const StTensor* t = st.find(s.name);
    if (!t) {
      problem("missing tensor '" + s.name + "' " + shape_string(s.shape));
      continue;
    }
    if (t->dtype == DType::I64) problem("tensor '" + s.name + "' has dtype I64 (need F32 or F64)");
    if (t->shape != s.shape)
      problem("tensor '" + s.name + "' has shape " + shape_string(t->shape) + ", the model needs " +
              shape_string(s.shape));
  }
  for (const StTensor& t : st.tensors)
    if (!tensors.find(t.name)) problem("unexpected tensor '" + t.name + "'");
  if (!problems.empty())
    throw std::runtime_error(path + ": does not match the " + model_name + " model:" + problems);
  for (const TensorSpec& s : tensors.specs()) {
    const std::vector<T> v = st.find(s.name)->template values<T>();
    // A NaN weight would otherwise surface only as a non-finite action, far from its cause.
    const auto bad = std::find_if(v.begin(), v.end(), [](T x) { return !std::isfinite(x); });
    if (bad != v.end())
      throw std::runtime_error(path + ": tensor '" + s.name + "' holds a non-finite value (" +
                               std::to_string(*bad) + ") at flat index " +
                               std::to_string(bad - v.begin()));
    std::copy(v.begin(), v.end(), params.begin() + static_cast<std::ptrdiff_t>(s.offset));
  }
}
template void load_tensors<float>(const SafeTensors&, const std::string&, const TensorList&,
                                  std::span<float>, const std::string&);
template void load_tensors<double>(const SafeTensors&, const std::string&, const TensorList&,
                                   std::span<double>, const std::string&);

template <class T>
void load_model(const SafeTensors& st, const std::string& path, Model<T>& model) {
  load_tensors(st, path, model.tensors(), model.params(), kind_name(model.kind()));
}
template void load_model<float>(const SafeTensors&, const std::string&, Model<float>&);
template void load_model<double>(const SafeTensors&, const std::string&, Model<double>&);

}  // namespace anymorph::policy
