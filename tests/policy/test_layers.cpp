// Every layer's backward against central finite differences, in double.
#include <omp.h>

#include <chrono>
#include <cmath>

#include <catch2/catch.hpp>

#include "fd.h"
#include "policy/models/anymorph.h"
#include "policy/nn/activation.h"
#include "policy/nn/attention.h"
#include "policy/nn/embedding.h"
#include "policy/nn/features.h"
#include "policy/nn/layernorm.h"
#include "policy/nn/linear.h"
#include "policy/nn/transformer.h"
#include "tools/policy_check.h"

using namespace anymorph::policy;
using namespace anymorph::policy::test;

namespace {
// A layer under test: parameters P (layout t), input x, loss = sum(out * cot).
struct Setup {
  TensorList t;
  std::vector<double> P, x, cot;
  std::mt19937_64 g{42};
  void init(std::size_t nx, std::size_t nout, double pscale = 0.5) {
    P = randn(t.total(), g, pscale);
    x = randn(nx, g);
    cot = randn(nout, g);
  }
};
}  // namespace

TEST_CASE("linear backward matches finite differences", "[layers]") {
  Setup s;
  const LinearLayout L = add_linear(s.t, "lin", 5, 7);
  const int R = 4;
  s.init(R * 5, R * 7);
  std::vector<double> out(R * 7);
  auto loss = [&] {
    linear_forward(MatmulPrecision::highest, out.data(), s.x.data(), s.P.data(), L, R);
    return dot(out, s.cot);
  };
  std::vector<double> dx(s.x.size(), 0.0), dP(s.P.size(), 0.0);
  loss();
  linear_backward(MatmulPrecision::highest, dx.data(), dP.data(), s.cot.data(), s.x.data(),
                  s.P.data(), L, R);
  check_gradient("linear dx", s.x, dx, loss);
  check_gradient("linear dP", s.P, dP, loss);
}

TEST_CASE("layernorm backward matches finite differences", "[layers]") {
  Setup s;
  const LayerNormLayout L = add_layernorm(s.t, "ln", 6);
  const int R = 5;
  s.init(R * 6, R * 6);
  std::vector<double> out(R * 6), mean(R), rstd(R);
  auto loss = [&] {
    layernorm_forward(out.data(), mean.data(), rstd.data(), s.x.data(), s.P.data(), L, R);
    return dot(out, s.cot);
  };
  loss();
  // the normalised rows have mean 0 and variance 1 before the affine part
  std::vector<double> dx(s.x.size(), 0.0), dP(s.P.size(), 0.0);
  layernorm_backward(dx.data(), dP.data(), s.cot.data(), s.x.data(), mean.data(), rstd.data(),
                     s.P.data(), L, R);
  check_gradient("layernorm dx", s.x, dx, loss);
  check_gradient("layernorm dP", s.P, dP, loss);
}

TEST_CASE("float layernorm, with and without the residual sum, matches double", "[layers]") {
  // R = 7: a block of 4 rows and 3 single rows; widths with and without a partial vector.
  for (const int C : {6, 16, 128, 133}) {
    INFO("C = " << C);
    const int R = 7;
    TensorList t;
    const LayerNormLayout L = add_layernorm(t, "ln", C);
    std::mt19937_64 g(C);
    const std::vector<double> Pd = randn(t.total(), g), xd = randn(R * C, g, 3.0),
                              resd = randn(R * C, g);
    std::vector<double> sumd(xd), outd(R * C), md(R), sd(R);
    for (std::size_t i = 0; i < sumd.size(); ++i) sumd[i] += resd[i];
    layernorm_forward(outd.data(), md.data(), sd.data(), sumd.data(), Pd.data(), L, R);
    const std::vector<float> P(Pd.begin(), Pd.end()), res(resd.begin(), resd.end());
    for (const bool residual : {false, true}) {
      INFO((residual ? "residual" : "plain"));
      std::vector<float> x(residual ? xd.begin() : sumd.begin(), residual ? xd.end() : sumd.end());
      std::vector<float> out(R * C), m(R), s(R);
      if (residual)
        layernorm_forward_residual(out.data(), m.data(), s.data(), x.data(), res.data(), P.data(),
                                   L, R);
      else
        layernorm_forward(out.data(), m.data(), s.data(), x.data(), P.data(), L, R);
      auto close = [](const auto& a, const std::vector<double>& b, double tol) {
        return max_rel_error(std::vector<double>(a.begin(), a.end()), b) < tol;
      };
      CHECK(close(out, outd, 1e-5));
      CHECK(close(m, md, 1e-5));
      CHECK(close(s, sd, 1e-5));
      CHECK(close(x, sumd, 1e-6));  // the residual sum is kept as the norm's input
    }
  }
}

TEST_CASE("float layernorm backward matches double, with and without parameter sums", "[layers]") {
  // R = 7: a block of 4 rows and 3 single rows; widths with and without a partial vector. dx is
  // accumulated into (or overwritten), dg and db added to what they held, and the columns of dx
  // past each row's end belong to the next row (the test checks them all).
  for (const int C : {6, 16, 32, 128, 133}) {
    INFO("C = " << C);
    const int R = 7;
    TensorList t;
    const LayerNormLayout L = add_layernorm(t, "ln", C);
    std::mt19937_64 g(C + 1);
    const std::vector<double> Pd = randn(t.total(), g), xd = randn(R * C, g, 3.0),
                              dyd = randn(R * C, g), dx0d = randn(R * C, g),
                              dP0d = randn(t.total(), g);
    std::vector<double> outd(R * C), md(R), sd(R);
    layernorm_forward(outd.data(), md.data(), sd.data(), xd.data(), Pd.data(), L, R);
    const std::vector<float> P(Pd.begin(), Pd.end()), x(xd.begin(), xd.end()),
        dy(dyd.begin(), dyd.end()), m(md.begin(), md.end()), s(sd.begin(), sd.end());
    for (const bool sums : {false, true})
      for (const bool accumulate : {false, true}) {
        INFO((sums ? "sums" : "no sums") << ", " << (accumulate ? "accumulate" : "overwrite"));
        std::vector<double> dxd(dx0d), dPd(dP0d);
        layernorm_backward(dxd.data(), sums ? dPd.data() : nullptr, dyd.data(), xd.data(),
                           md.data(), sd.data(), Pd.data(), L, R, accumulate);
        std::vector<float> dx(dx0d.begin(), dx0d.end()), dP(dP0d.begin(), dP0d.end());
        layernorm_backward(dx.data(), sums ? dP.data() : nullptr, dy.data(), x.data(), m.data(),
                           s.data(), P.data(), L, R, accumulate);
        CHECK(max_rel_error(std::vector<double>(dx.begin(), dx.end()), dxd) < 1e-5);
        CHECK(max_rel_error(std::vector<double>(dP.begin(), dP.end()), dPd) < 1e-5);
      }
  }
}

TEST_CASE("embedding gathers rows and scatters gradients to the rows used", "[layers]") {
  Setup s;
  const EmbeddingLayout L = add_embedding(s.t, "emb", 10, 3);
  const std::vector<int64_t> ids = {4, 1, 4};  // a repeated id must accumulate twice per sample
  const int B = 2, N = 3;
  s.init(0, B * N * 3);
  std::vector<double> out(B * N * 3);
  auto loss = [&] {
    embedding_forward(out.data(), 3, ids.data(), N, B, s.P.data(), L);
    return dot(out, s.cot);
  };
  loss();
  CHECK(out[3 * 1 + 2] == s.P[1 * 3 + 2]);
  std::vector<double> dP(s.P.size(), 0.0);
  embedding_backward(dP.data(), s.cot.data(), 3, ids.data(), N, B, L);
  for (int v : {0, 2, 3, 5, 6, 7, 8, 9})
    for (int c = 0; c < 3; ++c) CHECK(dP[v * 3 + c] == 0.0);
  check_gradient("embedding dP", s.P, dP, loss);
  CHECK_THROWS_WITH(check_ids(std::vector<int64_t>{3, 10}.data(), 2, 10, "obs_ids"),
                    Catch::Contains("obs_ids[1] = 10"));
}

TEST_CASE("relu, tanh and phi backward match finite differences", "[layers]") {
  std::mt19937_64 g(3);
  std::vector<double> x = randn(40, g), cot = randn(40, g), y(40);
  auto relu_loss = [&] {
    y = x;
    relu_forward(y.data(), y.size());
    return dot(y, cot);
  };
  relu_loss();
  std::vector<double> dx = cot;
  relu_backward(dx.data(), y.data(), dx.size());
  check_gradient("relu", x, dx, relu_loss);

  auto tanh_loss = [&] {
    tanh_forward(y.data(), x.data(), x.size());
    return dot(y, cot);
  };
  tanh_loss();
  std::fill(dx.begin(), dx.end(), 0.0);
  tanh_backward(dx.data(), cot.data(), y.data(), x.size());
  check_gradient("tanh", x, dx, tanh_loss);

  const int M = 12, R = 7;
  std::vector<double> s = randn(R, g, 0.01), f(R * M), fc = randn(R * M, g);
  auto phi_loss = [&] {
    phi_forward(f.data(), M, s.data(), R, M);
    return dot(f, fc);
  };
  phi_loss();
  // k_0 = 0.1 and k_{M/2-1} = 1000: phi(s) = [cos(0.1 s), sin(0.1 s), ..., sin(1000 s)]
  CHECK(f[0] == Approx(std::cos(0.1 * s[0])).epsilon(1e-15));
  CHECK(f[M - 1] == Approx(std::sin(1000.0 * s[0])).epsilon(1e-12));
  std::vector<double> ds(R, 0.0);
  phi_backward(ds.data(), fc.data(), M, f.data(), M, R, M);
  check_gradient("phi", s, ds, phi_loss, 1e-6, 300, 1e-7);
}

TEST_CASE("phi with a lower top frequency spans 0.1 ... k_max and keeps its derivative",
          "[layers]") {
  const int M = 10, H = M / 2, R = 5;
  // The paper's frequencies keep their bits whether or not k_max is given.
  for (int i = 0; i < H; ++i)
    CHECK(phi_frequency(i, M, 1000) == 0.1 * std::pow(10.0, 4.0 * i / (H - 1)));
  CHECK(phi_frequency(0, M, 3) == Approx(0.1));
  CHECK(phi_frequency(H - 1, M, 3) == Approx(3.0).epsilon(1e-14));
  for (int i = 1; i < H; ++i) CHECK(phi_frequency(i, M, 3) > phi_frequency(i - 1, M, 3));
  std::mt19937_64 g(11);
  std::vector<double> s = randn(R, g), f(R * M), fc = randn(R * M, g);
  auto loss = [&] {
    phi_forward(f.data(), M, s.data(), R, M, 3.0);
    return dot(f, fc);
  };
  loss();
  CHECK(f[M - 1] == Approx(std::sin(3.0 * s[0])).epsilon(1e-12));
  std::vector<double> ds(R, 0.0);
  phi_backward(ds.data(), fc.data(), M, f.data(), M, R, M, 3.0);
  check_gradient("phi k_max 3", s, ds, loss);
  // Float features follow the same frequencies.
  std::vector<float> sf(s.begin(), s.end()), ff(R * M);
  phi_forward(ff.data(), M, sf.data(), R, M, 3.0);
  CHECK(ff[M - 1] == Approx(std::sin(3.0 * double(sf[0]))).margin(1e-6));
  double k[H];
  CHECK_THROWS_WITH(phi_frequencies(k, M, 0.05), Catch::Contains("top frequency"));
  CHECK_THROWS_WITH(phi_frequencies(k, M, NAN), Catch::Contains("top frequency"));
  ModelConfig c = ModelConfig::small();
  c.act_k_max = 0;
  CHECK_THROWS_WITH(c.validate(), Catch::Contains("act_k_max"));
}

TEST_CASE("float phi is double phi rounded for arguments up to 1e5 rad", "[layers]") {
  // The float path reduces k x to [-pi, pi] in double and uses its own polynomial: it must stay
  // as accurate as rounding libm's double result, including at k = 1000 and |x| up to 100. M = 20
  // and 6 leave a tail of frequencies past the vector path's groups of 8; the column past M must
  // stay untouched.
  for (const int M : {32, 96, 20, 6}) {
    const int R = 2000, ld = M + 1;
    std::mt19937_64 g(5);
    std::vector<double> xd = randn(R, g, 20.0);
    xd[0] = 100.0, xd[1] = -100.0, xd[2] = 0.0, xd[3] = 3.14159265 / 0.1;
    std::vector<float> xf(xd.begin(), xd.end()), ff(std::size_t(R) * ld, -7.f);
    std::vector<double> xr(xf.begin(), xf.end()), fd(std::size_t(R) * ld);
    phi_forward(ff.data(), ld, xf.data(), R, M);
    phi_forward(fd.data(), ld, xr.data(), R, M);
    double worst = 0;
    for (int r = 0; r < R; ++r) {
      for (int c = 0; c < M; ++c) {
        const std::size_t i = std::size_t(r) * ld + c;
        worst = std::max(worst, std::abs(ff[i] - fd[i]));
      }
      REQUIRE(ff[std::size_t(r) * ld + M] == -7.f);
    }
    INFO("M " << M);
    CHECK(worst < 1e-7);
    CHECK(ff[2 * ld] == 1.0f);  // x = 0: cos 1, sin 0 exactly
    CHECK(ff[2 * ld + 1] == 0.0f);
  }
}

TEST_CASE("multi-head attention backward matches finite differences", "[layers]") {
  const int d = 8, H = 2, B = 2, Nq = 3, Nk = 5;
  SECTION("self-attention") {
    Setup s;
    const AttentionLayout L = add_attention(s.t, "sa", d, H);
    s.init(B * Nq * d, B * Nq * d);
    AttentionCache<double> c;
    AttentionScratch<double> sc;
    std::vector<double> out(B * Nq * d);
    auto loss = [&] {
      mha_forward(MatmulPrecision::highest, out.data(), c, s.x.data(),
                  static_cast<const double*>(nullptr), s.P.data(), L, B, Nq, Nq);
      return dot(out, s.cot);
    };
    loss();
    std::vector<double> w(B * Nq * Nq);
    attention_mean_over_heads(w.data(), c, H);
    for (int r = 0; r < B * Nq; ++r) {  // head-averaged softmax rows sum to one
      double sum = 0;
      for (int k = 0; k < Nq; ++k) sum += w[r * Nq + k];
      CHECK(sum == Approx(1.0).epsilon(1e-12));
    }
    std::vector<double> dx(s.x.size(), 0.0), dP(s.P.size(), 0.0);
    mha_backward(MatmulPrecision::highest, dx.data(), static_cast<double*>(nullptr), dP.data(),
                 s.cot.data(), c, s.x.data(), static_cast<const double*>(nullptr), s.P.data(), L,
                 sc);
    check_gradient("self-attention dx", s.x, dx, loss);
    check_gradient("self-attention dP", s.P, dP, loss);
  }
  // Nq = 3 of Nk = 5 at d = 8: folding is (just) the cheaper; both ways are checked.
  REQUIRE(fold_is_cheaper(d, H, Nq, Nk));
  REQUIRE_FALSE(fold_is_cheaper(d, H, Nk, Nq));
  for (const CrossAttention how : {CrossAttention::project_memory, CrossAttention::fold}) {
    const bool fold = how == CrossAttention::fold;
    DYNAMIC_SECTION("cross-attention, "
                    << (fold ? "k and v folded onto the queries" : "memory projected")) {
      Setup s;
      const AttentionLayout L = add_attention(s.t, "ca", d, H);
      s.init(B * Nq * d, B * Nq * d);
      std::vector<double> mem = randn(B * Nk * d, s.g);
      AttentionCache<double> c;
      AttentionScratch<double> sc;
      std::vector<double> out(B * Nq * d);
      auto loss = [&] {
        mha_forward(MatmulPrecision::highest, out.data(), c, s.x.data(), mem.data(), s.P.data(), L,
                    B, Nq, Nk, how);
        return dot(out, s.cot);
      };
      loss();
      CHECK(c.folded == fold);
      std::vector<double> dx(s.x.size(), 0.0), dm(mem.size(), 0.0), dP(s.P.size(), 0.0);
      mha_backward(MatmulPrecision::highest, dx.data(), dm.data(), dP.data(), s.cot.data(), c,
                   s.x.data(), mem.data(), s.P.data(), L, sc);
      check_gradient("cross-attention dq", s.x, dx, loss);
      check_gradient("cross-attention dmem", mem, dm, loss);
      check_gradient("cross-attention dP", s.P, dP, loss);
      // the query-only path (memory gradient not wanted) gives the same dq
      std::vector<double> dx2(s.x.size(), 0.0);
      mha_backward(MatmulPrecision::highest, dx2.data(), static_cast<double*>(nullptr),
                   static_cast<double*>(nullptr), s.cot.data(), c, s.x.data(), mem.data(),
                   s.P.data(), L, sc);
      for (std::size_t i = 0; i < dx.size(); ++i) CHECK(dx2[i] == Approx(dx[i]).epsilon(1e-12));
      // the other way gives the same outputs, head-averaged weights and gradients
      AttentionCache<double> c2;
      std::vector<double> out2(out.size()), w(B * Nq * Nk), w2(w.size());
      const auto other = fold ? CrossAttention::project_memory : CrossAttention::fold;
      mha_forward(MatmulPrecision::highest, out2.data(), c2, s.x.data(), mem.data(), s.P.data(), L,
                  B, Nq, Nk, other);
      loss();
      attention_mean_over_heads(w.data(), c, H);
      attention_mean_over_heads(w2.data(), c2, H);
      std::vector<double> dx3(dx.size(), 0.0), dm3(dm.size(), 0.0), dP3(dP.size(), 0.0);
      mha_backward(MatmulPrecision::highest, dx3.data(), dm3.data(), dP3.data(), s.cot.data(), c2,
                   s.x.data(), mem.data(), s.P.data(), L, sc);
      CHECK(max_rel_error(out2, out) < 1e-13);
      CHECK(max_rel_error(w2, w) < 1e-13);
      CHECK(max_rel_error(dx3, dx) < 1e-12);
      CHECK(max_rel_error(dm3, dm) < 1e-12);
      CHECK(max_rel_error(dP3, dP) < 1e-12);
      for (int r = 0; r < B * Nq; ++r) {  // head-averaged softmax rows sum to one
        double sum = 0;
        for (int k = 0; k < Nk; ++k) sum += w[r * Nk + k];
        CHECK(sum == Approx(1.0).epsilon(1e-12));
      }
    }
  }
}

TEST_CASE("float cross-attention, folded or projected, matches the double computation",
          "[layers]") {
  // The float products run the AVX-512 kernels (double runs Eigen): these shapes take their
  // strided, transposed and multi-block paths (d = 64 is a whole number of vectors, Nk = 70 is
  // not, 2 heads x 5 queries are 10 rows).
  const int d = 64, H = 2, B = 3, Nq = 5, Nk = 70;
  REQUIRE(fold_is_cheaper(d, H, Nq, Nk));
  Setup s;
  const AttentionLayout L = add_attention(s.t, "ca", d, H);
  s.init(B * Nq * d, B * Nq * d, 0.2);
  const std::vector<double> mem = randn(B * Nk * d, s.g);
  struct Result {
    std::vector<double> out, w, dx, dm, dP;
  };
  auto run = [&](auto zero, MatmulPrecision mm, CrossAttention how, bool panels) {
    using T = decltype(zero);
    const std::vector<T> P(s.P.begin(), s.P.end()), x(s.x.begin(), s.x.end()),
        m(mem.begin(), mem.end()), cot(s.cot.begin(), s.cot.end());
    AttentionCache<T> c;
    AttentionScratch<T> sc;
    std::vector<T> out(x.size()), w(B * Nq * Nk), dx(x.size()), dm(m.size()), dP(P.size());
    MemoryPanels mp;
    if constexpr (std::is_same_v<T, float>) {
      memory_panels_size(mp, mm, panels ? B : 0);
      pack_memory_panels(mp, mm, m.data(), Nk, d, Team{});
    }
    mha_size(c, L, B, Nq, Nk, false, how);
    mha_forward_rows(Matmul{mm}, out.data(), c, x.data(), m.data(), P.data(), L, Team{}, &mp);
    attention_mean_over_heads(w.data(), c, H);
    mha_backward(mm, dx.data(), dm.data(), dP.data(), cot.data(), c, x.data(), m.data(), P.data(),
                 L, sc, &mp);
    auto d64 = [](const std::vector<T>& v) { return std::vector<double>(v.begin(), v.end()); };
    return Result{d64(out), d64(w), d64(dx), d64(dm), d64(dP)};
  };
  const Result want = run(0.0, MatmulPrecision::highest, CrossAttention::project_memory, false);
  for (const MatmulPrecision mm : {MatmulPrecision::highest, MatmulPrecision::medium})
    for (const CrossAttention how : {CrossAttention::project_memory, CrossAttention::fold}) {
      const double tol = bf16_products(mm) ? 3e-2 : 1e-5;
      INFO(matmul_precision_name(mm) << (how == CrossAttention::fold ? ", folded" : ", projected"));
      const Result got = run(0.f, mm, how, false);
      CHECK(max_rel_error(got.out, want.out) < tol);
      CHECK(max_rel_error(got.w, want.w) < tol);
      CHECK(max_rel_error(got.dx, want.dx) < tol);
      CHECK(max_rel_error(got.dm, want.dm) < tol);
      CHECK(max_rel_error(got.dP, want.dP) < tol);
      if (how == CrossAttention::fold) {  // the memory packed beforehand: the same bits
        const Result packed = run(0.f, mm, how, true);
        CHECK(packed.out == got.out);
        CHECK(packed.dx == got.dx);
        CHECK(packed.dm == got.dm);
        CHECK(packed.dP == got.dP);
      }
    }
}

TEST_CASE("an encoder layer run sample by sample gives each sample's bits alone, both ways",
          "[layers]") {
  // N = 70 >= 64 tokens: a batch on one thread goes sample by sample through the layer (L2
  // locality); batch 1 takes the batch-wide path. Both must give the same bits, per sample.
  const int d = 32, H = 2, ff = 48, B = 3, N = 70;
  auto check = [&](auto zero, MatmulPrecision mm) {
    using T = decltype(zero);
    INFO(sizeof(T) << "-byte scalar, " << matmul_precision_name(mm));
    TensorList t;
    const EncoderLayerLayout L = add_encoder_layer(t, "e", d, H, ff);
    std::mt19937_64 g(7);
    const std::vector<double> Pd = randn(t.total(), g, 0.3), xd = randn(B * N * d, g);
    const std::vector<T> P(Pd.begin(), Pd.end()), x(xd.begin(), xd.end());
    const std::vector<double> cotd = randn(B * N * d, g);
    const std::vector<T> cot(cotd.begin(), cotd.end());
    EncoderLayerCache<T> all, one;
    LayerScratch<T> s;
    encoder_layer_forward(Matmul{mm}, all, x.data(), P.data(), L, B, N);
    std::vector<T> dx(x.size(), T(0)), dP(P.size(), T(0)), dx1(N * d), dP1(P.size()),
        dPsum(P.size(), T(0));
    encoder_layer_backward(Matmul{mm}, dx.data(), dP.data(), cot.data(), all, x.data(), P.data(), L,
                           s);
    for (int b = 0; b < B; ++b) {
      const std::size_t o = static_cast<std::size_t>(b) * N * d;
      encoder_layer_forward(Matmul{mm}, one, x.data() + o, P.data(), L, 1, N);
      CHECK(std::equal(one.out.begin(), one.out.end(), all.out.begin() + o));
      CHECK(std::equal(one.sa.p.begin(), one.sa.p.end(),
                       all.sa.p.begin() + static_cast<std::size_t>(b) * H * N * N));
      CHECK(std::equal(one.h.begin(), one.h.end(), all.h.begin() + b * N * ff));
      std::fill(dx1.begin(), dx1.end(), T(0));
      std::fill(dP1.begin(), dP1.end(), T(0));
      encoder_layer_backward(Matmul{mm}, dx1.data(), dP1.data(), cot.data() + o, one, x.data() + o,
                             P.data(), L, s);
      CHECK(std::equal(dx1.begin(), dx1.end(), dx.begin() + o));  // rows see only their sample
      for (std::size_t i = 0; i < dP1.size(); ++i) dPsum[i] += dP1[i];
    }
    // the weight gradients are the samples' sums (added in another order: rounding only)
    const std::vector<double> got(dP.begin(), dP.end()), want(dPsum.begin(), dPsum.end());
    CHECK(max_rel_error(got, want) < (sizeof(T) == 8 ? 1e-13 : 1e-5));
  };
  check(0.0, MatmulPrecision::highest);
  check(0.f, MatmulPrecision::highest);
  check(0.f, MatmulPrecision::medium);
}

TEST_CASE("encoder and decoder stacks backward match finite differences", "[layers]") {
  const int d = 8, H = 2, ff = 12, B = 2, Ns = 4, Na = 3;
  Setup s;
  std::vector<EncoderLayerLayout> enc;
  std::vector<DecoderLayerLayout> dec;
  for (int l = 0; l < 2; ++l)
    enc.push_back(add_encoder_layer(s.t, std::string(1, 'e').append(std::to_string(l)), d, H, ff));
  const LayerNormLayout en = add_layernorm(s.t, "en", d);
  for (int l = 0; l < 2; ++l)
    dec.push_back(add_decoder_layer(s.t, std::string(1, 'd').append(std::to_string(l)), d, H, ff));
  const LayerNormLayout dn = add_layernorm(s.t, "dn", d);
  s.init(B * Ns * d, B * Na * d);
  std::vector<double> y = randn(B * Na * d, s.g);
  EncoderCache<double> ec;
  DecoderCache<double> dc;
  LayerScratch<double> sc;
  auto loss = [&] {
    encoder_forward(MatmulPrecision::highest, ec, s.x.data(), s.P.data(), enc, en, B, Ns);
    decoder_forward(MatmulPrecision::highest, dc, y.data(), ec.out.data(), s.P.data(), dec, dn, B,
                    Na, Ns);
    return dot(dc.out, s.cot);
  };
  loss();
  std::vector<double> dx(s.x.size(), 0.0), dy(y.size(), 0.0), dmem(B * Ns * d, 0.0),
      dP(s.P.size(), 0.0);
  decoder_backward(MatmulPrecision::highest, dy.data(), dmem.data(), dP.data(), s.cot.data(), dc,
                   y.data(), ec.out.data(), s.P.data(), dec, dn, sc);
  encoder_backward(MatmulPrecision::highest, dx.data(), dP.data(), dmem.data(), ec, s.x.data(),
                   s.P.data(), enc, en, sc);
  check_gradient("stack d(src)", s.x, dx, loss);
  check_gradient("stack d(tgt)", y, dy, loss);
  check_gradient("stack dP", s.P, dP, loss, 1e-6, 600);
}

TEST_CASE("actor and critic backward match finite differences", "[layers][model]") {
  const ModelConfig cfg{20, 9, 4, 8, 8, 2, 10, 2};
  const std::vector<int64_t> obs = {3, 7, 0, 19, 7}, act = {8, 2, 5};
  const int B = 2;
  for (Kind kind : {Kind::Actor, Kind::Critic}) {
    Model<double> m(cfg, kind);
    m.init(5);
    std::mt19937_64 g(9);
    // larger weights than the default init so that no path is negligible
    for (double& p : m.params()) p += randn(1, g, 0.3)[0];
    std::vector<double> state = randn(B * 5, g, 0.05), action = randn(B * 3, g, 0.05),
                        cot = randn(B * 3, g), out(B * 3);
    std::vector<double> params(m.params().begin(), m.params().end());
    Workspace<double> ws;
    auto loss = [&] {
      std::copy(params.begin(), params.end(), m.params().begin());
      m.forward(ws, {obs, act, state.data(), action.data(), B}, out.data());
      return dot(out, cot);
    };
    loss();
    m.zero_grad();
    std::vector<double> ds(state.size(), 0.0), da(action.size(), 0.0);
    BackwardRequest<double> req;
    req.d_state = ds.data();
    if (kind == Kind::Critic) req.d_action = da.data();
    m.backward(ws, cot.data(), req);
    const std::vector<double> dP(m.grads().begin(), m.grads().end());
    const std::string k = kind_name(kind);
    std::string ds_name = k, dp_name = k;  // (not k + "...": GCC 12 -Wrestrict false positive)
    ds_name += " d(state)";
    dp_name += " dP";
    check_gradient(ds_name, state, ds, loss, 1e-6, 300, 1e-7);
    check_gradient(dp_name, params, dP, loss, 1e-6, 800);
    {
      // Without d(state) the obs projection's input gradient is formed for the embedding
      // columns only: the parameter gradients must not change.
      loss();
      m.zero_grad();
      BackwardRequest<double> params_only;
      std::vector<double> da_scratch(action.size(), 0.0);
      if (kind == Kind::Critic) params_only.d_action = da_scratch.data();
      m.backward(ws, cot.data(), params_only);
      for (std::size_t i = 0; i < dP.size(); ++i)
        REQUIRE(m.grads()[i] == Approx(dP[i]).epsilon(1e-12).margin(1e-15));
    }
    if (kind == Kind::Critic) {
      check_gradient("critic d(action)", action, da, loss, 1e-6, 300, 1e-7);
      // the actor-update path (d(action) only) must agree with the full backward
      std::vector<double> da2(action.size(), 0.0);
      loss();
      m.zero_grad();
      m.backward(ws, cot.data(), {false, nullptr, da2.data()});
      for (std::size_t i = 0; i < da.size(); ++i) CHECK(da2[i] == Approx(da[i]).epsilon(1e-12));
      for (double gr : m.grads()) REQUIRE(gr == 0.0);
    }
  }
}

TEST_CASE("the observation features' top frequency reaches the forward and the state gradient",
          "[layers][model]") {
  ModelConfig cfg{20, 9, 4, 8, 8, 2, 10, 1};
  const std::vector<int64_t> obs = {3, 7, 0, 19, 7}, act = {8, 2, 5};
  const int B = 2;
  std::mt19937_64 g(11);
  const std::vector<double> state0 = randn(B * 5, g, 0.5);
  std::vector<double> out_paper(B * 3), out_low(B * 3);
  for (double k_max : {1000.0, 5.0}) {
    cfg.obs_k_max = k_max;
    Model<double> m(cfg, Kind::Actor);
    m.init(5);
    for (double& p : m.params()) p *= 4;  // so that the head's output is not negligible
    Workspace<double> ws;
    std::vector<double> state = state0, cot = randn(B * 3, g), out(B * 3);
    auto loss = [&] {
      m.forward(ws, {obs, act, state.data(), nullptr, B}, out.data());
      return dot(out, cot);
    };
    loss();
    (k_max == 1000 ? out_paper : out_low) = out;
    m.zero_grad();
    std::vector<double> ds(state.size(), 0.0);
    BackwardRequest<double> req;
    req.d_state = ds.data();
    m.backward(ws, cot.data(), req);
    if (k_max == 5) check_gradient("actor d(state), k_max 5", state, ds, loss, 1e-6, 300, 1e-7);
  }
  // Same weights, other features: the outputs must differ.
  double diff = 0;
  for (int i = 0; i < B * 3; ++i) diff = std::max(diff, std::abs(out_paper[i] - out_low[i]));
  CHECK(diff > 1e-6);
  cfg.obs_k_max = 0.05;
  CHECK_THROWS_WITH(cfg.validate(), Catch::Contains("obs_k_max"));
}

TEST_CASE("model forward rejects bad inputs with a clear message", "[model]") {
  Model<double> m(ModelConfig{20, 9, 4, 8, 8, 2, 10, 1}, Kind::Critic);
  Workspace<double> ws;
  std::vector<double> s(2, 0.0), a(1, 0.0), out(1);
  const std::vector<int64_t> obs = {1, 25}, act = {0};
  CHECK_THROWS_WITH(m.forward(ws, {obs, act, s.data(), a.data(), 1}, out.data()),
                    Catch::Contains("obs_ids[1] = 25"));
  CHECK_THROWS_WITH(
      m.forward(ws, {std::vector<int64_t>{1, 2}, act, s.data(), nullptr, 1}, out.data()),
      Catch::Contains("needs the action"));
  CHECK_THROWS_WITH((ModelConfig{20, 9, 4, 8, 8, 3, 10, 1}.validate()),
                    Catch::Contains("heads = 3"));
  CHECK_THROWS_WITH((ModelConfig{20, 9, 4, 7, 8, 2, 10, 1}.validate()), Catch::Contains("M = 7"));
}

TEST_CASE("batch slicing over threads is exact and deterministic", "[model]") {
  const ModelConfig cfg{20, 9, 4, 8, 8, 2, 10, 2};
  const std::vector<int64_t> obs = {3, 7, 0, 19}, act = {8, 2};
  // 7: uneven slices (3 threads: 2, 2, 3 samples); 2: too few to slice, the threads share the
  // forward by rows and heads (a team of 2 or 3) and the backward by columns.
  const int B = GENERATE(7, 2);
  INFO("batch " << B);
  Model<double> m(cfg, Kind::Critic);
  m.init(2);
  std::mt19937_64 g(1);
  const std::vector<double> state = randn(B * 4, g), action = randn(B * 2, g, 0.3),
                            cot = randn(B * 2, g);
  check_thread_slicing([&](int) {
    std::vector<double> out(B * 2), ds(B * 4, 0.0), da(B * 2, 0.0), attn(B * 2 * 4);
    Workspace<double> ws;
    m.forward(ws, {obs, act, state.data(), action.data(), B}, out.data());
    m.cross_attention_last(ws, attn.data());
    m.zero_grad();
    m.backward(ws, cot.data(), {true, ds.data(), da.data()});
    return NamedResults{{"out", out},
                        {"attention", attn},
                        {"grads", {m.grads().begin(), m.grads().end()}},
                        {"d_state", ds},
                        {"d_action", da}};
  });
}

namespace {
// A paper-size float model of either kind on 133 sensors and 6 motors, with random inputs for up
// to max_batch samples; run() gives a forward's outputs followed by its last cross-attention.
struct PaperForward {
  Kind kind;
  Model<float> m;
  std::vector<int64_t> obs = std::vector<int64_t>(133), act = {0, 1, 2, 3, 4, 5};
  std::vector<float> state, action;
  PaperForward(Kind k, uint64_t init_seed, uint64_t input_seed, int max_batch)
      : kind(k), m(ModelConfig::paper(), k), state(max_batch * 133), action(max_batch * 6) {
    m.init(init_seed);
    for (int i = 0; i < 133; ++i) obs[i] = i;
    std::mt19937_64 g(input_seed);
    std::normal_distribution<float> nd;
    for (float& x : state) x = nd(g);
    for (float& x : action) x = std::tanh(nd(g));
  }
  std::vector<float> run(Workspace<float>& ws, int B) {
    std::vector<float> out(B * 6), attn(B * 6 * 133);
    m.forward(ws, {obs, act, state.data(), kind == Kind::Critic ? action.data() : nullptr, B},
              out.data());
    m.cross_attention_last(ws, attn.data());
    out.insert(out.end(), attn.begin(), attn.end());
    return out;
  }
};
}  // namespace

TEST_CASE("a float forward is bit-identical on 1 and 2 threads, at both matmul precisions",
          "[model]") {
  // At batches 1 to 3 the threads share the pass by rows and heads (Team); at batch 4 they take
  // two samples each. Either way every output element is computed by the same instructions (a
  // row's products do not depend on the rows around it). Builds without the AVX-512 kernel
  // multiply with Eigen, whose blocking depends on a product's row count: there the two thread
  // counts agree to rounding, and each alone repeats its own bits.
  const Kind kind = GENERATE(Kind::Actor, Kind::Critic);
  INFO(kind_name(kind));
  PaperForward f(kind, 4, 2, 4);
  Model<float>& m = f.m;
  auto run = [&](int threads, int B) {
    omp_set_num_threads(threads);
    Workspace<float> ws;
    return f.run(ws, B);
  };
  const int saved = omp_get_max_threads();
  for (MatmulPrecision mm : {MatmulPrecision::highest, MatmulPrecision::medium})
    for (int B : {1, 2, 3, 4}) {
      m.set_matmul_precision(mm);
      INFO("matmul precision " << matmul_precision_name(mm) << ", batch " << B);
      const std::vector<float> one = run(1, B), two = run(2, B);
      if constexpr (float_kernel_available()) {
        CHECK(one == two);
        // the first sample of the batch is the batch-1 result
        if (B > 1) CHECK(std::equal(one.begin(), one.begin() + 6, run(1, 1).begin()));
      } else {
        CHECK(max_rel_error(std::vector<double>(one.begin(), one.end()),
                            std::vector<double>(two.begin(), two.end())) < 1e-5);
        CHECK(run(2, B) == two);
      }
    }
  omp_set_num_threads(saved);
}

TEST_CASE("a team's forward gives the same bits however its rows are split", "[model]") {
  // Batch 1-3 on 2 threads: the rows are cut where TeamSplit says (adapted to the threads' speeds
  // from pass to pass). Fixed uneven cuts, down to a thread with no decoder row, must give the
  // one-thread result; so must a run of passes that adapts them. (Without the AVX-512 kernel the
  // cuts stay equal, Eigen's rounding depending on the rows a thread takes: agreement to 1e-5.)
  // Batch 2 shares its 12 decoder rows; batch 1 (6 motor rows) shares them or leaves them to
  // thread 0 as StageChoice says: its first four passes (below) take each way twice.
  const Kind kind = GENERATE(Kind::Actor, Kind::Critic);
  const int B = GENERATE(1, 2);
  INFO(kind_name(kind) << ", batch " << B);
  PaperForward f(kind, 5, 3, 2);
  auto run = [&](Workspace<float>& ws) { return f.run(ws, B); };
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  Workspace<float> ws1;
  const std::vector<float> one = run(ws1);
  omp_set_num_threads(2);
  Workspace<float> ws;
  for (double s0 : {0.5, 0.1, 0.9, 0.37, 0.75}) {
    INFO("thread 0's share " << s0);
    ws.split.set_shares({s0, 1 - s0});
    const std::vector<float> two = run(ws);
    if constexpr (float_kernel_available()) {
      CHECK(two == one);
    } else {
      CHECK(max_rel_error(std::vector<double>(one.begin(), one.end()),
                          std::vector<double>(two.begin(), two.end())) < 1e-5);
    }
  }
  for (int pass = 0; pass < 20; ++pass) {  // the shares adapt; the outputs do not change
    const std::vector<float> two = run(ws);
    if constexpr (float_kernel_available()) REQUIRE(two == one);
  }
  const auto shares = ws.split.shares();
  REQUIRE(shares.size() == 2);
  CHECK(shares[0] + shares[1] == Approx(1.0));
  CHECK(shares[0] >= 0.25 - 1e-12);
  CHECK(shares[0] <= 0.75 + 1e-12);
  omp_set_num_threads(saved);
}

TEST_CASE("a SpinBarrier releases its team together and says when", "[model]") {
  // The cuts' rates count the time up to the team's last release (exec/slices.h run_team): it must
  // fall between the first arrival and the end of the region, and every thread must have passed it.
  SpinBarrier barrier;
  std::vector<double> waited(2, 0.0);
  barrier.init(2, waited.data());
  std::vector<int> before(2, 0), after(2, 0);
  std::vector<std::chrono::steady_clock::time_point> arrived(2);
  const auto start = std::chrono::steady_clock::now();
#pragma omp parallel num_threads(2)
  {
    const int t = omp_get_thread_num();
    if (omp_get_num_threads() == 2) {
      if (t == 1) {  // arrive late: thread 0's wait must show it
        const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(20);
        while (std::chrono::steady_clock::now() < until) {
        }
      }
      before[t] = 1;
      arrived[t] = std::chrono::steady_clock::now();
      barrier.wait(t);
      after[t] = before[0] + before[1];  // both arrived before either left
    }
  }
  const auto end = std::chrono::steady_clock::now();
  REQUIRE(after == std::vector<int>{2, 2});
  CHECK(barrier.released() >= start + std::chrono::milliseconds(20));
  CHECK(barrier.released() <= end);
  // Thread 0 waited at least from its own arrival to the late one's; on a busy machine it may
  // itself start late, so the gap is measured rather than assumed to be the 20 ms.
  const double gap = std::chrono::duration<double>(arrived[1] - arrived[0]).count();
  INFO("thread 1 arrived " << gap * 1e3 << " ms after thread 0");
  if (gap > 0.005) {
    CHECK(waited[0] >= 0.9 * gap);
    CHECK(waited[1] < waited[0]);
  }
}

TEST_CASE("StageChoice keeps to the faster way and checks the other now and then", "[model]") {
  StageChoice c;
  const long period = StageChoice::kPeriod, trial = StageChoice::kTrial;
  // Each way runs twice first, shared then alone; the first pass of each (the caches hold the
  // other way's data) is not counted.
  REQUIRE(c.shared());
  c.update(1e-3);  // the very first pass: weights packed, everything cold
  REQUIRE(c.shared());
  c.update(80e-6);
  REQUIRE_FALSE(c.shared());
  c.update(500e-6);
  REQUIRE_FALSE(c.shared());
  c.update(95e-6);
  CHECK(c.mean(true) == Approx(80e-6));
  CHECK(c.mean(false) == Approx(95e-6));
  // Shared is faster: in each period, trial passes run alone and the rest share.
  auto count_shared = [&](long passes, double shared_s, double alone_s) {
    long n = 0;
    for (long p = 0; p < passes; ++p) {
      const bool s = c.shared();
      n += s;
      c.update(s ? shared_s : alone_s);
    }
    return n;
  };
  count_shared(period, 80e-6, 95e-6);  // to the start of a period
  CHECK(count_shared(period, 80e-6, 95e-6) == period - trial);
  // The first pass after each change of way does not count, however slow: the means stay put.
  CHECK(c.mean(true) == Approx(80e-6));
  CHECK(c.mean(false) == Approx(95e-6));
  // The machine changes (the cores move apart): alone becomes the faster way, and the choice
  // follows within a few of its checks.
  count_shared(10 * period, 97e-6, 64e-6);
  CHECK(c.mean(false) < c.mean(true));
  CHECK(count_shared(period, 97e-6, 64e-6) == trial);
  // A pass the VM stalled counts as at most twice its way's mean; nonsense is ignored.
  const double alone = c.mean(false);
  REQUIRE_FALSE(c.shared());
  c.update(1.0);
  CHECK(c.mean(false) == Approx(0.9 * alone + 0.1 * 2 * alone));
  const double shared_mean = c.mean(true), alone_mean = c.mean(false);
  c.update(-1.0);
  c.update(std::nan(""));
  CHECK(c.mean(true) == shared_mean);
  CHECK(c.mean(false) == alone_mean);
}

TEST_CASE("TeamSplit moves rows towards the thread that waits", "[model]") {
  TeamSplit split;
  const double* cuts = split.cuts(2);
  CHECK(cuts[0] == 0.0);
  CHECK(cuts[1] == Approx(0.5));
  CHECK(cuts[2] == Approx(1.0));
  // Thread 0 waited 30% of a 1 s pass at half the rows: it is 1/0.7 times as fast, so the balance
  // point gives it 0.5/0.7 / (0.5/0.7 + 0.5/1.0) = 0.588 of the rows; each update goes halfway.
  const std::vector<double> waited = {0.3, 0.0};
  split.update(waited, 1.0);
  const double balance = (0.5 / 0.7) / (0.5 / 0.7 + 0.5);
  CHECK(split.shares()[0] == Approx(0.5 + 0.5 * (balance - 0.5)));
  CHECK(split.shares()[0] + split.shares()[1] == Approx(1.0));
  cuts = split.cuts(2);
  CHECK(cuts[1] == Approx(split.shares()[0]));
  // A thread that does nothing but wait cannot take more than 1.5 / nt of the rows.
  for (int i = 0; i < 50; ++i) split.update(std::vector<double>{0.999, 0.0}, 1.0);
  CHECK(split.shares()[0] <= 0.75 + 1e-9);
  CHECK(split.shares()[0] > 0.7);
  // Waits that do not match the team, or a pass of no time, change nothing.
  const double before = split.shares()[0];
  split.update(std::vector<double>{0.1}, 1.0);
  split.update(waited, 0.0);
  CHECK(split.shares()[0] == before);
  // A team of another size starts from equal shares.
  cuts = split.cuts(3);
  CHECK(cuts[1] == Approx(1.0 / 3));
  CHECK(cuts[2] == Approx(2.0 / 3));
}

TEST_CASE("a float forward sees every change of the weights through its packed panels", "[model]") {
  // The forward multiplies by weight panels packed once per change of the weights; a stale
  // panel would give the old model's outputs. Each change is checked against a fresh model
  // holding the same weights (which packs from scratch).
  const ModelConfig cfg{20, 9, 4, 8, 16, 2, 24, 2};
  const std::vector<int64_t> obs = {3, 7, 0, 19, 5}, act = {8, 2, 4};
  const int B = 3;
  std::mt19937_64 g(6);
  std::normal_distribution<float> nd;
  std::vector<float> state(B * 5);
  for (float& x : state) x = nd(g);
  Model<float> m(cfg, Kind::Actor);
  m.init(1);
  Workspace<float> ws;
  auto run = [&](const Model<float>& model) {
    Workspace<float> w;
    std::vector<float> out(B * 3);
    model.forward(w, {obs, act, state.data(), nullptr, B}, out.data());
    return out;
  };
  auto fresh = [&] {
    Model<float> f(cfg, Kind::Actor);
    f.copy_params_from(m);
    f.set_matmul_precision(m.matmul_precision());
    return run(f);
  };
  std::vector<float> before = run(m);
  auto changed = [&](const char* what) {
    INFO(what);
    const std::vector<float> now = run(m);
    CHECK(now != before);
    CHECK(now == fresh());
    before = now;
  };
  for (float& w : m.params().subspan(m.layout().obs_proj.w, 40)) w *= 1.5f;
  changed("params()");
  for (float& w : m.param("transformer.encoder.layers.1.linear2.weight")) w = -w;
  changed("param(name)");
  for (float& w : m.param("transformer.decoder.layers.0.multihead_attn.in_proj_weight")) w *= 2.f;
  changed("param(name), the cross-attention's k|v rows");
  Model<float> other(cfg, Kind::Actor);
  other.init(9);
  m.copy_params_from(other);
  changed("copy_params_from");
  m.init(3);
  changed("init");
  if (bf16_matmul_available()) {
    m.set_matmul_precision(MatmulPrecision::medium);
    changed("set_matmul_precision");
  }
  // Forwards running at once on one model (one environment per thread) after a change all see
  // the new weights.
  // (The reference is computed inside a region too: without AVX-512 the products are Eigen's,
  // whose blocking, hence last bits, differ between one thread and several.)
  for (float& w : m.param("head.weight")) w *= 3.f;
  std::vector<float> want;
  std::vector<std::vector<float>> outs(4);
#pragma omp parallel num_threads(2)
  {
#pragma omp single
    want = fresh();
#pragma omp for schedule(static, 1)
    for (int i = 0; i < 4; ++i) outs[i] = run(m);
  }
  for (const auto& o : outs) CHECK(o == want);
}

TEST_CASE("backward after a failed forward is an error, not a stale pass", "[model]") {
  Model<double> m(ModelConfig{20, 9, 4, 8, 8, 2, 10, 1}, Kind::Actor);
  Workspace<double> ws;
  std::vector<double> s(2, 0.0), out(1), dout(1, 1.0);
  const std::vector<int64_t> obs = {1, 2}, bad = {1, 99}, act = {0};
  CHECK_THROWS_WITH(m.backward(ws, dout.data(), {}), Catch::Contains("no forward pass"));
  m.forward(ws, {obs, act, s.data(), nullptr, 1}, out.data());
  CHECK_THROWS(m.forward(ws, {bad, act, s.data(), nullptr, 1}, out.data()));
  CHECK_THROWS_WITH(m.backward(ws, dout.data(), {}), Catch::Contains("no forward pass"));
}
