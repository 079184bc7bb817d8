// The limb-based baselines (Amorpheus, SMP): every backward against central finite differences
// in double (parameters, state and action), the output layout (one value per motor, the torso
// dropped), their errors, and their safetensors files.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <limits>
#include <numeric>

#include "fd.h"
#include "policy/models/families.h"

using namespace anymorph::policy;
using namespace anymorph::policy::test;

namespace {

// A 6-body tree with a two-child torso and a two-child limb, motors listed out of body order:
//   0 torso -> 1 -> 2 (-> 3, 4);  0 -> 5
struct Tree {
  std::vector<int> parent{-1, 0, 1, 2, 2, 0};
  std::vector<int> motor_body{3, 1, 5, 2, 4};
  int nb() const { return int(parent.size()); }
  int na() const { return int(motor_body.size()); }
};

// d(sum(out * cot)) against finite differences for parameters, state and (critic) action.
void check_network(Network<double>& net, const Tree& tree, int B, uint64_t seed) {
  std::mt19937_64 g(seed);
  const int Ns = 19 * tree.nb(), Na = tree.na();
  const bool critic = net.kind() == Kind::Critic;
  net.init(seed);
  std::vector<double> P(net.params().begin(), net.params().end());
  for (double& p : P) p += 0.05 * randn(1, g)[0];  // off the init's exact zeros (biases)
  std::vector<double> state = randn(static_cast<std::size_t>(B) * Ns, g);
  std::vector<double> action = randn(static_cast<std::size_t>(B) * Na, g, 0.5);
  const std::vector<double> cot = randn(static_cast<std::size_t>(B) * Na, g);
  const std::vector<int64_t> none;
  const auto ws = net.make_workspace();
  std::vector<double> out(static_cast<std::size_t>(B) * Na);
  auto loss = [&] {
    std::copy(P.begin(), P.end(), net.params().begin());
    net.forward(*ws,
                {none,
                 none,
                 {tree.parent, tree.motor_body},
                 state.data(),
                 critic ? action.data() : nullptr,
                 B},
                out.data());
    return dot(out, cot);
  };
  loss();
  std::vector<double> ds(state.size(), 0.0), da(action.size(), 0.0);
  net.zero_grad();
  net.backward(*ws, cot.data(), {true, ds.data(), critic ? da.data() : nullptr});
  const std::vector<double> dP(net.grads().begin(), net.grads().end());
  const std::string who = net.family() + " " + kind_name(net.kind());
  check_gradient(who + " d params", P, dP, loss, 1e-6, 600);
  check_gradient(who + " d state", state, ds, loss, 1e-6, 600);
  if (critic) check_gradient(who + " d action", action, da, loss, 1e-6, 600);
  // The critic's actor-update request (d action only, no weight gradients) gives the same
  // d(action) and leaves the gradients alone.
  if (critic) {
    loss();
    std::vector<double> da2(action.size(), 0.0);
    net.zero_grad();
    net.backward(*ws, cot.data(), {false, nullptr, da2.data()});
    CHECK(max_abs_diff(da, da2) < 1e-12);
    double g2 = 0;
    for (double v : net.grads()) g2 = std::max(g2, std::abs(v));
    CHECK(g2 == 0.0);
  }
}

NetworkSpec tiny(const std::string& family) {
  NetworkSpec s;
  s.family = family;
  s.amorpheus = {19, 8, 2, 12, 2};
  s.smp = {19, 5, 6, 7, 6, 2};
  return s;
}

}  // namespace

TEST_CASE("amorpheus actor and critic backward match finite differences", "[baselines]") {
  const Tree tree;
  for (Kind k : {Kind::Actor, Kind::Critic}) {
    auto net = make_network<double>(tiny("amorpheus"), k);
    check_network(*net, tree, 3, 11);
  }
}

TEST_CASE("baseline batch slicing over threads is exact and deterministic", "[baselines]") {
  for (const char* family : {"amorpheus", "smp"}) {
    INFO(family);
    const Tree tree;
    const int B = 7, Ns = 19 * tree.nb(), Na = tree.na();  // uneven slices
    auto net = make_network<double>(tiny(family), Kind::Critic);
    net->init(3);
    std::mt19937_64 g(4);
    const std::vector<double> state = randn(B * Ns, g), action = randn(B * Na, g, 0.5),
                              cot = randn(B * Na, g);
    const std::vector<int64_t> none;
    check_thread_slicing([&](int) {
      std::vector<double> out(B * Na), ds(B * Ns, 0.0), da(B * Na, 0.0);
      const auto ws = net->make_workspace();
      net->forward(*ws,
                   {none, none, {tree.parent, tree.motor_body}, state.data(), action.data(), B},
                   out.data());
      net->zero_grad();
      net->backward(*ws, cot.data(), {true, ds.data(), da.data()});
      return NamedResults{{"out", out},
                          {"grads", {net->grads().begin(), net->grads().end()}},
                          {"d_state", ds},
                          {"d_action", da}};
    });
  }
}

TEST_CASE("smp actor and critic backward match finite differences", "[baselines]") {
  const Tree tree;
  for (Kind k : {Kind::Actor, Kind::Critic}) {
    auto net = make_network<double>(tiny("smp"), k);
    check_network(*net, tree, 3, 12);
  }
}

TEST_CASE("baselines give one output per motor in action order and drop the torso", "[baselines]") {
  for (const std::string family : {"amorpheus", "smp"}) {
    INFO(family);
    auto net = make_network<double>(tiny(family), Kind::Actor);
    net->init(3);
    Tree tree;
    std::mt19937_64 g(5);
    const std::vector<double> state = randn(19 * tree.nb() * 2, g);
    const std::vector<int64_t> none;
    auto ws = net->make_workspace();
    std::vector<double> a(2 * tree.na()), b(2 * tree.na());
    net->forward(*ws, {none, none, {tree.parent, tree.motor_body}, state.data(), nullptr, 2},
                 a.data());
    for (double v : a) CHECK(std::abs(v) < 1.0);  // tanh
    // Listing the motors in another order permutes the outputs the same way.
    Tree swapped = tree;
    std::swap(swapped.motor_body[0], swapped.motor_body[3]);
    net->forward(*ws, {none, none, {swapped.parent, swapped.motor_body}, state.data(), nullptr, 2},
                 b.data());
    for (int i = 0; i < 2; ++i) {
      CHECK(a[i * 5 + 0] == b[i * 5 + 3]);
      CHECK(a[i * 5 + 3] == b[i * 5 + 0]);
      CHECK(a[i * 5 + 1] == b[i * 5 + 1]);
    }
  }
}

TEST_CASE("baselines reject bad limb views and too many children", "[baselines]") {
  const std::vector<int64_t> none;
  std::vector<double> state(19 * 4, 0.1), out(3);
  auto amorph = make_network<double>(tiny("amorpheus"), Kind::Actor);
  auto ws = amorph->make_workspace();
  const std::vector<int> parent{-1, 0, 0, 0}, motors{1, 2, 3}, dup{1, 1, 3}, torso{0, 1, 2};
  CHECK_THROWS_WITH(
      amorph->forward(*ws, {none, none, {parent, dup}, state.data(), nullptr, 1}, out.data()),
      Catch::Contains("each motor drives its own non-root body"));
  CHECK_THROWS_WITH(
      amorph->forward(*ws, {none, none, {parent, torso}, state.data(), nullptr, 1}, out.data()),
      Catch::Contains("motor 0 drives body 0"));
  CHECK_THROWS_WITH(amorph->forward(*ws, {none, none, {}, state.data(), nullptr, 1}, out.data()),
                    Catch::Contains("needs the body tree"));
  // A torso with 3 children, for an SMP built with 2 message slots.
  auto smp = make_network<double>(tiny("smp"), Kind::Actor);
  auto sws = smp->make_workspace();
  CHECK_THROWS_WITH(
      smp->forward(*sws, {none, none, {parent, motors}, state.data(), nullptr, 1}, out.data()),
      Catch::Contains("more than 2 children"));
  CHECK_THROWS_WITH(make_network<float>(
                        [] {
                          NetworkSpec s;
                          s.family = "foo";
                          return s;
                        }(),
                        Kind::Actor),
                    Catch::Contains("available: anymorph, amorpheus, smp"));
}

TEST_CASE("baseline weights round-trip through safetensors with PyTorch names", "[baselines]") {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("anymorph_baselines_st_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  for (const std::string family : {"amorpheus", "smp"}) {
    INFO(family);
    NetworkSpec spec = tiny(family);
    spec.smp.max_children = 3;
    auto net = make_network<float>(spec, Kind::Actor);
    net->init(9);
    const std::string path = (dir / (family + ".safetensors")).string();
    save_network(path, *net);
    const auto back = load_network(path);
    REQUIRE(back->family() == family);
    CHECK(back->kind() == Kind::Actor);
    CHECK(std::equal(back->params().begin(), back->params().end(), net->params().begin()));
    CHECK(back->metadata() == net->metadata());
    if (family == "smp") CHECK(back->metadata().at("max_children") == "3");
    const Kind critic = Kind::Critic;
    CHECK_THROWS_WITH(load_network(path, &critic), Catch::Contains("not a critic"));
    // A non-finite weight is refused at load, as for AnyMorph's files.
    net->params()[net->tensors().specs().front().offset] = std::numeric_limits<float>::infinity();
    save_network(path, *net);
    CHECK_THROWS_WITH(load_network(path),
                      Catch::Contains("'" + net->tensors().specs().front().name +
                                      "' holds a non-finite value (inf)"));
  }
  auto a = make_network<float>(tiny("amorpheus"), Kind::Critic);
  CHECK(a->tensors().find("encoder.weight") != nullptr);
  CHECK(a->tensors().find("transformer_encoder.layers.1.self_attn.in_proj_weight") != nullptr);
  CHECK(a->tensors().find("transformer_encoder.norm.weight") != nullptr);
  CHECK(a->tensors().find("decoder.weight")->shape == std::vector<int64_t>{1, 8 + 20});
  auto s = make_network<float>(tiny("smp"), Kind::Actor);
  CHECK(s->tensors().find("up.fc2.weight")->shape == std::vector<int64_t>{6, 6 + 5 * 2});
  CHECK(s->tensors().find("down.msg_base.l3.weight")->shape == std::vector<int64_t>{5 * 2, 6});
  std::filesystem::remove_all(dir);
}
