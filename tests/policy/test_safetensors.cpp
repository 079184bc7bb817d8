// Checkpoints: round trips, PyTorch names, and clear errors for mismatched or corrupt files.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include "policy/io/safetensors.h"

using namespace anymorph::policy;

namespace {
const ModelConfig kCfg{30, 10, 4, 8, 8, 2, 12, 2};

std::string tmp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("anymorph_policy_test_" + name)).string();
}
std::vector<unsigned char> file_bytes(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}
}  // namespace

TEST_CASE("model checkpoints round trip with PyTorch names and metadata", "[safetensors]") {
  Model<double> m(kCfg, Kind::Critic);
  m.init(11);
  const std::string p = tmp_path("rt.safetensors");
  save_model(p, m, DType::F64);
  const SafeTensors st = read_safetensors(p);
  CHECK(st.metadata.at("kind") == "critic");
  CHECK(st.metadata.at("d") == "8");
  REQUIRE(st.find("transformer.decoder.layers.1.multihead_attn.in_proj_weight"));
  CHECK(st.find("transformer.decoder.layers.1.multihead_attn.in_proj_weight")->shape ==
        std::vector<int64_t>{24, 8});
  CHECK(st.find("transformer.encoder.norm.bias"));
  CHECK(st.find("act_proj.weight")->shape == std::vector<int64_t>{8, 12});  // critic: D + M
  const auto [cfg, kind] = checkpoint_config(st, p);
  CHECK(cfg == kCfg);
  CHECK(kind == Kind::Critic);
  Model<double> back(cfg, kind);
  load_model(p, back);
  CHECK(std::equal(m.params().begin(), m.params().end(), back.params().begin()));
  // F32 checkpoint into a float model: exactly the rounded values
  save_model(p, m, DType::F32);
  Model<float> f(cfg, kind);
  load_model(p, f);
  for (std::size_t i = 0; i < f.params().size(); ++i)
    REQUIRE(f.params()[i] == static_cast<float>(m.params()[i]));
  std::filesystem::remove(p);
}

TEST_CASE("an actor's observation top frequency travels with its weights", "[safetensors]") {
  ModelConfig c = kCfg;
  c.obs_k_max = 7.5;
  Model<double> m(c, Kind::Actor);
  m.init(3);
  const std::string p = tmp_path("obs_kmax.safetensors");
  save_model(p, m, DType::F64);
  SafeTensors st = read_safetensors(p);
  CHECK(st.metadata.at("obs_k_max") == "7.5");
  CHECK(checkpoint_config(st, p).first.obs_k_max == 7.5);
  // Files from before the key existed hold the paper's frequencies.
  st.metadata.erase("obs_k_max");
  CHECK(checkpoint_config(st, p).first.obs_k_max == 1000);
  std::filesystem::remove(p);
}

TEST_CASE("a critic's action top frequency travels with its weights", "[safetensors]") {
  ModelConfig c = kCfg;
  c.act_k_max = 2.5;
  Model<double> m(c, Kind::Critic);
  m.init(3);
  const std::string p = tmp_path("kmax.safetensors");
  save_model(p, m, DType::F64);
  SafeTensors st = read_safetensors(p);
  CHECK(st.metadata.at("act_k_max") == "2.5");
  CHECK(checkpoint_config(st, p).first == c);
  // Files from before the key existed hold the paper's frequencies.
  st.metadata.erase("act_k_max");
  CHECK(checkpoint_config(st, p).first.act_k_max == 1000);
  st.metadata["act_k_max"] = "fast";
  CHECK_THROWS_WITH(checkpoint_config(st, p), Catch::Contains("'act_k_max' = 'fast'"));
  // Actors have no action input: their files carry no such key.
  Model<double> actor(kCfg, Kind::Actor);
  save_model(p, actor, DType::F64);
  CHECK(read_safetensors(p).metadata.count("act_k_max") == 0);
  std::filesystem::remove(p);
}

TEST_CASE("loading names every missing, unexpected and mis-shaped tensor", "[safetensors]") {
  Model<double> actor(kCfg, Kind::Actor);
  const std::string p = tmp_path("mismatch.safetensors");
  save_model(p, actor, DType::F64);
  Model<double> critic(kCfg, Kind::Critic);
  CHECK_THROWS_WITH(load_model(p, critic),
                    Catch::Contains("'act_proj.weight' has shape [8, 4], the model needs [8, 12]"));
  ModelConfig deeper = kCfg;
  deeper.layers = 3;
  Model<double> d3(deeper, Kind::Actor);
  CHECK_THROWS_WITH(
      load_model(p, d3),
      Catch::Contains("missing tensor 'transformer.encoder.layers.2.linear1.weight'"));
  ModelConfig shallow = kCfg;
  shallow.layers = 1;
  Model<double> d1(shallow, Kind::Actor);
  CHECK_THROWS_WITH(load_model(p, d1),
                    Catch::Contains("unexpected tensor 'transformer.decoder.layers.1.norm3.bias'"));
  std::filesystem::remove(p);
}

TEST_CASE("loading refuses weights that hold a NaN or an infinity, naming the tensor",
          "[safetensors]") {
  Model<double> m(kCfg, Kind::Actor);
  m.init(2);
  const std::string p = tmp_path("nonfinite.safetensors");
  const auto& specs = m.tensors().specs();
  const TensorSpec& last = specs[specs.size() / 2];
  REQUIRE(last.shape.size() == 2);  // a matrix: it has an element at flat index 1
  m.params()[last.offset + 1] = std::numeric_limits<double>::quiet_NaN();
  save_model(p, m, DType::F32);
  Model<float> back(kCfg, Kind::Actor);
  CHECK_THROWS_WITH(load_model(p, back),
                    Catch::Contains(p) && Catch::Contains("'" + last.name + "'") &&
                        Catch::Contains("non-finite") && Catch::Contains("flat index 1"));
  m.params()[last.offset + 1] = std::numeric_limits<double>::infinity();
  save_model(p, m, DType::F64);
  Model<double> back64(kCfg, Kind::Actor);
  CHECK_THROWS_WITH(load_model(p, back64), Catch::Contains("non-finite value (inf)"));
  std::filesystem::remove(p);
}

TEST_CASE("corrupt safetensors files give clear errors", "[safetensors]") {
  Model<double> m(kCfg, Kind::Actor);
  m.init(1);
  const std::string p = tmp_path("corrupt.safetensors");
  save_model(p, m, DType::F64);
  const std::vector<unsigned char> good = file_bytes(p);
  std::filesystem::remove(p);
  REQUIRE_NOTHROW(parse_safetensors(good, "good"));

  auto bad = good;
  bad.resize(good.size() - 9);  // truncated data
  CHECK_THROWS_WITH(parse_safetensors(bad, "t.st"), Catch::Contains("t.st") &&
                                                        Catch::Contains("outside the") &&
                                                        Catch::Contains("truncated"));
  bad = good;
  bad.resize(100);  // truncated inside the header
  CHECK_THROWS_WITH(parse_safetensors(bad, "t.st"), Catch::Contains("exceeds the file size"));
  CHECK_THROWS_WITH(parse_safetensors({1, 2, 3}, "t.st"), Catch::Contains("shorter than"));
  bad = good;
  std::memset(bad.data(), 0xff, 8);  // absurd header length
  CHECK_THROWS_WITH(parse_safetensors(bad, "t.st"), Catch::Contains("exceeds the file size"));

  auto with_header = [&](std::string h) {
    h.append((8 - h.size() % 8) % 8, ' ');
    std::vector<unsigned char> f(8 + h.size() + 16, 0);
    const uint64_t n = h.size();
    std::memcpy(f.data(), &n, 8);
    std::memcpy(f.data() + 8, h.data(), h.size());
    return f;
  };
  CHECK_THROWS_WITH(parse_safetensors(with_header("{\"a\": {\"dtype\": \"BF16\", \"shape\": [2], "
                                                  "\"data_offsets\": [0, 4]}}"),
                                      "x"),
                    Catch::Contains("unsupported dtype 'BF16'"));
  CHECK_THROWS_WITH(parse_safetensors(with_header("{\"a\": {\"dtype\": \"F32\", \"shape\": [3], "
                                                  "\"data_offsets\": [0, 8]}}"),
                                      "x"),
                    Catch::Contains("has 8 bytes but shape [3] of F32 needs 12"));
  CHECK_THROWS_WITH(parse_safetensors(with_header("{\"a\": {\"dtype\": \"F32\", \"shape\": [-3], "
                                                  "\"data_offsets\": [0, 8]}}"),
                                      "x"),
                    Catch::Contains("non-negative integer"));
  CHECK_THROWS_WITH(parse_safetensors(with_header("{\"a\": {\"dtype\": \"F32\""), "x"),
                    Catch::Contains("corrupt safetensors header at byte"));
  CHECK_THROWS_WITH(parse_safetensors(with_header("[1, 2]"), "x"),
                    Catch::Contains("not a JSON object"));

  // random damage to the header never crashes: it parses or throws runtime_error
  std::mt19937_64 g(5);
  uint64_t hlen;
  std::memcpy(&hlen, good.data(), 8);
  for (int it = 0; it < 300; ++it) {
    bad = good;
    for (int k = 0; k < 3; ++k) bad[8 + g() % hlen] = static_cast<unsigned char>(g());
    try {
      (void)parse_safetensors(bad, "fuzz");
    } catch (const std::runtime_error&) {
    }
  }
  CHECK_THROWS_WITH(read_safetensors(tmp_path("does_not_exist")), Catch::Contains("cannot open"));
}

TEST_CASE("initialisation follows PyTorch's defaults and the seed", "[init]") {
  const ModelConfig c{200, 50, 16, 8, 32, 2, 48, 2};
  Model<double> m(c, Kind::Actor), same(c, Kind::Actor), other(c, Kind::Actor);
  m.init(3);
  same.init(3);
  other.init(4);
  CHECK(std::equal(m.params().begin(), m.params().end(), same.params().begin()));
  CHECK_FALSE(std::equal(m.params().begin(), m.params().end(), other.params().begin()));
  auto stats = [&](const char* name) {
    const auto v = m.param(name);
    double mean = 0, sq = 0, amax = 0;
    for (double x : v) {
      mean += x;
      sq += x * x;
      amax = std::max(amax, std::abs(x));
    }
    mean /= v.size();
    return std::array<double, 3>{mean, std::sqrt(sq / v.size() - mean * mean), amax};
  };
  const auto e = stats("obs_embedding.weight");  // N(0, 1), 3200 values
  CHECK(std::abs(e[0]) < 0.06);
  CHECK(e[1] == Approx(1.0).margin(0.05));
  const auto h = stats("head.weight");  // U(-3e-3, 3e-3)
  CHECK(h[2] <= 3e-3);
  CHECK(h[2] > 2e-3);
  CHECK(stats("head.bias")[2] == 0.0);
  const double xavier = std::sqrt(6.0 / (3 * 32 + 32));  // in_proj_weight [96, 32]
  const auto ip = stats("transformer.encoder.layers.0.self_attn.in_proj_weight");
  CHECK(ip[2] <= xavier);
  CHECK(ip[1] == Approx(xavier / std::sqrt(3.0)).epsilon(0.05));
  CHECK(stats("transformer.encoder.layers.0.self_attn.in_proj_bias")[2] == 0.0);
  CHECK(stats("transformer.decoder.layers.1.multihead_attn.out_proj.bias")[2] == 0.0);
  const auto b1 = stats("transformer.encoder.layers.1.linear1.bias");  // U(+-1/sqrt(32))
  CHECK(b1[2] <= 1 / std::sqrt(32.0));
  CHECK(b1[2] > 0.5 / std::sqrt(32.0));
  const auto pw = stats("obs_proj.weight");  // kaiming a=sqrt(5): U(+-1/sqrt(D+M))
  CHECK(pw[2] <= 1 / std::sqrt(24.0));
  CHECK(pw[1] == Approx(1 / std::sqrt(24.0) / std::sqrt(3.0)).epsilon(0.05));
  CHECK(stats("transformer.decoder.norm.weight")[0] == 1.0);
  CHECK(stats("transformer.decoder.layers.0.norm3.bias")[2] == 0.0);
}
