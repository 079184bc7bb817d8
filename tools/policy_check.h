// Parity of this implementation with a reference (PyTorch) run: the inputs, outputs and
// gradients of torch_ref.py's fixture files. Used by the tests and `anymorph policy check`.
#pragma once
#include <span>
#include <string>
#include <vector>

#include "policy/io/safetensors.h"
#include "policy/kernels/gemm.h"

namespace anymorph::policy {

// max_i |got_i - want_i| / max_i |want_i| (a tensor-scale relative error: entries near zero,
// such as the untouched rows of an embedding gradient, do not blow it up). 0 when both are 0.
double max_rel_error(std::span<const double> got, std::span<const double> want);

struct ParityEntry {
  std::string name;  // "output", "cross_attention_last", "grad_state", "grad:<param>", ...
  double rel_error = 0;
  std::size_t numel = 0;
};

struct ParityReport {
  Kind kind = Kind::Actor;
  ModelConfig config;
  std::vector<ParityEntry> entries;
  double worst() const;
};

// Loads the weights into a Model<T>, runs it on io's inputs (obs_ids, act_ids, state, [action]),
// and compares output and cross_attention_last; with io's cotangent, also grad_state and
// grad_action; with `grads` (nullable), every parameter gradient d(sum(output*cotangent))/dtheta.
// The kind is the weights' metadata `kind`, else critic exactly when io holds `action`. The model
// multiplies at `mm` (float only; see gemm.h).
template <class T>
ParityReport run_parity(const SafeTensors& weights, const std::string& weights_path,
                        const SafeTensors& io, const std::string& io_path, const SafeTensors* grads,
                        const std::string& grads_path,
                        MatmulPrecision mm = MatmulPrecision::highest);

}  // namespace anymorph::policy
