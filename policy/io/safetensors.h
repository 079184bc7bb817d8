// safetensors files (the format of torch_ref.py's save_safetensors): an 8-byte little-endian
// header length N, N bytes of JSON {name: {dtype, shape, data_offsets}, "__metadata__": {k: v}},
// then the raw little-endian data. Reading checks every length, offset and shape against the
// file and throws std::runtime_error naming the file and the offending entry.
#pragma once
#include <cstdint>
#include <map>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "policy/models/anymorph.h"

namespace anymorph::policy {

enum class DType { F32, F64, I64 };
const char* dtype_name(DType t);

struct StTensor {
  std::string name;
  DType dtype = DType::F64;
  std::vector<int64_t> shape;
  std::vector<unsigned char> bytes;  // raw little-endian data
  std::size_t numel() const;
  // The values converted to T (F32/F64/I64 to any arithmetic T).
  template <class T>
  std::vector<T> values() const;
};

struct SafeTensors {
  std::map<std::string, std::string> metadata;
  std::vector<StTensor> tensors;                        // in data-offset order
  const StTensor* find(const std::string& name) const;  // nullptr when absent
  // Like find, but throws naming the file's role (`what`) when absent.
  const StTensor& at(const std::string& name, const std::string& what) const;
  template <class T>
  void add(std::string name, DType dtype, std::vector<int64_t> shape, const T* data);
};

SafeTensors read_safetensors(const std::string& path);
// Parses an in-memory file; `path` only labels error messages.
SafeTensors parse_safetensors(const std::vector<unsigned char>& file, const std::string& path);
void write_safetensors(const std::string& path, const SafeTensors& st);

// Model checkpoints: tensors named and shaped as PyTorch's state_dict, __metadata__ holding kind,
// V_obs, V_act, D, M, d, heads, ff, layers (torch_ref.py's keys).
template <class T>
void save_model(const std::string& path, const Model<T>& model, DType dtype = DType::F32);
// What save_model writes, before it is written (callers may add metadata).
template <class T>
SafeTensors model_safetensors(const Model<T>& model, DType dtype = DType::F32);
// The config and kind a checkpoint describes: from __metadata__, or inferred from the shapes
// (heads then defaults to 2, the paper's value).
std::pair<ModelConfig, Kind> checkpoint_config(const SafeTensors& st, const std::string& path);
// Copies every tensor of `tensors` from st into `params` after checking names, shapes and dtypes
// (F32 or F64); throws listing every missing, unexpected or mis-shaped tensor ("does not match
// the <model_name> model"), or naming the first non-finite value.
template <class T>
void load_tensors(const SafeTensors& st, const std::string& path, const TensorList& tensors,
                  std::span<T> params, const std::string& model_name);
// load_tensors into an AnyMorph model.
template <class T>
void load_model(const SafeTensors& st, const std::string& path, Model<T>& model);
template <class T>
void load_model(const std::string& path, Model<T>& model) {
  load_model(read_safetensors(path), path, model);
}

}  // namespace anymorph::policy
