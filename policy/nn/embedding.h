// Token embedding (torch.nn.Embedding): rows of a table gathered by id. The backward touches only
// the rows of the ids used (a sparse set of rows of the dense gradient, as PyTorch's dense grad).
#pragma once
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

#include "policy/nn/params.h"

namespace anymorph::policy {

// Throws when an id is outside [0, vocab): the table would be read out of bounds.
inline void check_ids(const int64_t* ids, int n, int vocab, const char* what) {
  for (int i = 0; i < n; ++i)
    if (ids[i] < 0 || ids[i] >= vocab)
      throw std::out_of_range(std::string(what) + "[" + std::to_string(i) +
                              "] = " + std::to_string(ids[i]) + " is outside the vocabulary [0, " +
                              std::to_string(vocab) + ")");
}

// Rows [r0, r0 + R) of samples of N tokens: row r, columns [0, dim), of out [*, ldout] =
// E[ids[r % N]].
template <class T>
void embedding_rows(T* out, int ldout, const int64_t* ids, int N, std::size_t r0, int R, const T* P,
                    const EmbeddingLayout& L) {
  for (std::size_t r = r0; r < r0 + R; ++r)
    std::memcpy(out + r * ldout, P + L.w + ids[r % N] * L.dim, sizeof(T) * L.dim);
}
// out [B*N, ldout] columns [0, dim) = E[ids[n]] for every sample b (row b*N + n).
template <class T>
void embedding_forward(T* out, int ldout, const int64_t* ids, int N, int B, const T* P,
                       const EmbeddingLayout& L) {
  embedding_rows(out, ldout, ids, N, 0, B * N, P, L);
}

// dE[ids[n]] += sum over b of dout[b*N + n, 0:dim). Serial in (b, n) order: repeated ids
// accumulate deterministically.
template <class T>
void embedding_backward(T* dP, const T* dout, int lddout, const int64_t* ids, int N, int B,
                        const EmbeddingLayout& L) {
  for (int b = 0; b < B; ++b)
    for (int n = 0; n < N; ++n) {
      T* g = dP + L.w + ids[n] * L.dim;
      const T* d = dout + (static_cast<std::size_t>(b) * N + n) * lddout;
      for (int c = 0; c < L.dim; ++c) g[c] += d[c];
    }
}

}  // namespace anymorph::policy
