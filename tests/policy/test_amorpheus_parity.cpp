// Amorpheus against PyTorch 1.13: tests/data/make_amorpheus_fixture.py builds the same network
// with torch.nn (TransformerEncoder, the authors' parameter names) in float64 and stores its
// weights, inputs, outputs and gradients; here they must agree to 1e-9 relative.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "policy/io/safetensors.h"
#include "policy/models/amorpheus.h"

using namespace anymorph::policy;

namespace {

const std::string kDir = std::string(ANYMORPH_SOURCE_DIR) + "/tests/data/amorpheus/";

// Largest |a - b| relative to the largest |b|: the tensors mix tiny and large entries.
double rel_err(const std::vector<double>& a, const std::vector<double>& b) {
  REQUIRE(a.size() == b.size());
  double diff = 0, scale = 1e-300;
  for (std::size_t i = 0; i < a.size(); ++i) {
    diff = std::max(diff, std::abs(a[i] - b[i]));
    scale = std::max(scale, std::abs(b[i]));
  }
  return diff / scale;
}

void parity(Kind kind, const std::string& name) {
  const std::string wpath = kDir + name + "_weights.safetensors";
  const SafeTensors w = read_safetensors(wpath);
  const SafeTensors io = read_safetensors(kDir + name + "_io.safetensors");
  const SafeTensors g = read_safetensors(kDir + name + "_grads.safetensors");
  AmorpheusConfig cfg;
  cfg.in = metadata_int(w.metadata, "in", wpath);
  cfg.d_model = metadata_int(w.metadata, "d", wpath);
  cfg.heads = metadata_int(w.metadata, "heads", wpath);
  cfg.ff = metadata_int(w.metadata, "ff", wpath);
  cfg.layers = metadata_int(w.metadata, "layers", wpath);
  Amorpheus<double> net(cfg, kind);
  // Every PyTorch tensor has exactly one counterpart of the same name and shape.
  REQUIRE(w.tensors.size() == net.tensors().specs().size());
  for (const TensorSpec& t : net.tensors().specs()) {
    const StTensor& s = w.at(t.name, "weights");
    REQUIRE(s.shape == t.shape);
    const std::vector<double> v = s.values<double>();
    std::copy(v.begin(), v.end(), net.params().begin() + static_cast<std::ptrdiff_t>(t.offset));
  }

  auto ints = [&](const char* key) {
    const std::vector<int64_t> v = io.at(key, "io").values<int64_t>();
    return std::vector<int>(v.begin(), v.end());
  };
  const std::vector<int> parent = ints("parent"), motor_body = ints("motor_body");
  const std::vector<double> state = io.at("state", "io").values<double>();
  const int B = static_cast<int>(io.at("state", "io").shape[0]);
  const int Na = static_cast<int>(motor_body.size());
  std::vector<double> action;
  if (kind == Kind::Critic) action = io.at("action", "io").values<double>();
  NetInputs<double> in;
  in.limbs = {parent, motor_body};
  in.state = state.data();
  in.action = action.empty() ? nullptr : action.data();
  in.batch = B;

  auto ws = net.make_workspace();
  std::vector<double> out(static_cast<std::size_t>(B) * Na);
  net.forward(*ws, in, out.data());
  CHECK(rel_err(out, io.at("output", "io").values<double>()) < 1e-9);

  const std::vector<double> cot = io.at("cotangent", "io").values<double>();
  std::vector<double> ds(state.size(), 0.0), da(action.size(), 0.0);
  net.zero_grad();
  net.backward(*ws, cot.data(),
               {.param_grads = true,
                .d_state = ds.data(),
                .d_action = kind == Kind::Critic ? da.data() : nullptr});
  CHECK(rel_err(ds, io.at("grad_state", "io").values<double>()) < 1e-9);
  if (kind == Kind::Critic) CHECK(rel_err(da, io.at("grad_action", "io").values<double>()) < 1e-9);
  for (const TensorSpec& t : net.tensors().specs()) {
    INFO(t.name);
    const auto begin = net.grads().begin() + static_cast<std::ptrdiff_t>(t.offset);
    const std::vector<double> mine(begin, begin + static_cast<std::ptrdiff_t>(t.size));
    CHECK(rel_err(mine, g.at(t.name, "grads").values<double>()) < 1e-9);
  }
}

}  // namespace

TEST_CASE("amorpheus actor matches PyTorch in double", "[amorpheus][parity]") {
  parity(Kind::Actor, "actor");
}

TEST_CASE("amorpheus critic matches PyTorch in double", "[amorpheus][parity]") {
  parity(Kind::Critic, "critic");
}
