#include "dplan/model/flops.hpp"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <vector>

#include "dplan/model/diffusion_planner.hpp"
#include "dplan/model/layers.hpp"
#include "model/detail/linear_kernel.hpp"

namespace dplan::model {

namespace {

double mm(double m, double n, double k) { return 2.0 * m * n * k; }

// A Mixer stack on N items of V input tokens with Cin input channels (token-major layout),
// pooled by forward_mean.
double mixer_stack(double n, double v, double cin, double c, double t, std::int64_t depth) {
  double f = mm(v * n, c, cin) + mm(v * n, c, c);  // channel_pre_project
  f += mm(t, n * c, v) + mm(t, n * c, t);          // token_pre_project
  for (std::int64_t i = 0; i < depth; ++i) {
    f += 2 * mm(t, n * c, t);  // tokens_mlp
    const bool last = i + 1 == depth;
    f += mm(t * n, c, c) + (last ? mm(n, c, c) : mm(t * n, c, c));  // channels_mlp
  }
  return f;
}

}  // namespace

SceneCounts count_scene(const ModelInputs& in, const ModelConfig& cfg) {
  SceneCounts s;
  auto nb = in.neighbor_agents_past[0].slice(-1, 0, 8);
  s.agents = nb.ne(0).any(-1).any(-1).sum().item<std::int64_t>();
  s.statics = in.static_objects[0].ne(0).any(-1).sum().item<std::int64_t>();
  s.lanes = in.lanes[0].slice(-1, 0, 8).ne(0).any(-1).any(-1).sum().item<std::int64_t>();
  auto cur = in.neighbor_agents_past[0]
                 .slice(0, 0, cfg.predicted_neighbor_num)
                 .select(1, -1)
                 .slice(-1, 0, 4);
  s.neighbors = cur.ne(0).any(-1).sum().item<std::int64_t>();
  s.route = in.route_lanes[0].slice(-1, 0, 4).ne(0).any().item<bool>();
  return s;
}

PlanFlops plan_flops(const ModelConfig& c, const SceneCounts& s, std::int64_t samples,
                     std::int64_t evaluations, bool skip_missing) {
  const auto d = static_cast<double>(c.hidden_dim);
  const auto ch = static_cast<double>(c.mixer_channels_dim);
  const auto tk = static_cast<double>(c.mixer_tokens_dim);
  const auto h = static_cast<double>(c.mlp_hidden_dim());
  PlanFlops f;
  f.evaluations = evaluations;
  // Encoders.
  const auto na = static_cast<double>(s.agents), nl = static_cast<double>(s.lanes);
  const auto ns = static_cast<double>(s.statics);
  f.encoder += mixer_stack(na, static_cast<double>(c.time_len), 9, ch, tk, c.encoder_depth);
  f.encoder += mm(na, ch, 3) + mm(na, d, ch) + mm(na, d, d);
  f.encoder += mixer_stack(nl, static_cast<double>(c.lane_len), 8, ch, tk, c.encoder_depth);
  f.encoder += mm(nl, ch, 1) + mm(nl, ch, 4) + mm(nl, d, ch) + mm(nl, d, d);
  f.encoder += mm(ns, d, static_cast<double>(c.static_objects_state_dim)) + mm(ns, d, d);
  const auto tokens = static_cast<double>(c.token_num());
  f.encoder += mm(tokens, d, 7);
  // Fusion: valid tokens + one representative of the padded ones.
  const double valid = na + ns + nl;
  const double n = valid < tokens ? valid + 1 : tokens;
  for (std::int64_t i = 0; i < c.encoder_depth; ++i) {
    f.encoder += mm(n, d, d) + mm(n, 2 * d, d);  // q; k, v
    f.encoder += 2 * mm(n, n, d);                // scores, mixing (all heads)
    f.encoder += mm(n, d, d) + mm(n, h, d) + mm(n, d, h);
  }
  // Decoder setup.
  const auto rc = static_cast<double>(c.route_channels_dim);
  const auto rt = static_cast<double>(c.route_tokens_dim);
  const auto pts = static_cast<double>(c.route_num * c.route_len);
  if (s.route) {
    f.setup += mm(pts, rc, 4) + mm(pts, rc, rc) + mm(rt, rc, pts) + mm(rt, rc, rt);
    f.setup += 2 * mm(rt, rc, rt) + mm(rt, rc, rc) + mm(1, rc, rc);
    f.setup += mm(1, d, rc) + mm(1, d, d);
  }
  const auto depth = static_cast<double>(c.decoder_depth);
  f.setup += depth * mm(tokens, 2 * d, d);  // cross-attention keys and values
  const auto steps = static_cast<double>(evaluations);
  f.setup += mm(steps, d, static_cast<double>(c.frequency_embedding_size)) + mm(steps, d, d);
  f.setup += depth * mm(steps, 6 * d, d) + mm(steps, 2 * d, d);
  // One evaluation.
  const double p = skip_missing ? 1.0 + static_cast<double>(s.neighbors)
                                : static_cast<double>(c.predicted_agents());
  const auto k = static_cast<double>(samples);
  const double rows = k * p;
  const auto out = static_cast<double>(c.output_dim());
  const auto hp = static_cast<double>(c.preproj_hidden_dim);
  f.per_eval += mm(rows, hp, out) + mm(rows, d, hp);
  for (std::int64_t i = 0; i < c.decoder_depth; ++i) {
    f.per_eval += mm(rows, 3 * d, d) + k * 2 * mm(p, p, d) + mm(rows, d, d);  // self-attention
    f.per_eval += mm(rows, h, d) + mm(rows, d, h);                            // mlp1
    f.per_eval += mm(rows, d, d) + 2 * mm(rows, tokens, d) + mm(rows, d, d);  // cross-attention
    f.per_eval += mm(rows, h, d) + mm(rows, d, h);                            // mlp2
  }
  f.per_eval += mm(rows, 4 * d, d) + mm(rows, out, 4 * d);  // final layer
  return f;
}

namespace {

double process_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t m = v.size() / 2;
  return v.size() % 2 == 1 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

}  // namespace

GemmRate blas_gemm_rate(std::int64_t n, int reps) {
  torch::NoGradGuard no_grad;
  auto gen = make_generator(3);
  const auto a = torch::randn({n, n}, gen), b = torch::randn({n, n}, gen);
  auto c = torch::empty({n, n});
  std::vector<double> wall, cpu;
  for (int i = 0; i < reps + 3; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = process_cpu_ms();
    torch::mm_out(c, a, b);
    if (i < 3) continue;
    wall.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    cpu.push_back(process_cpu_ms() - c0);
  }
  const double flop = 2.0 * static_cast<double>(n * n * n);
  return {flop / (median(wall) * 1e-3) * 1e-9, flop / (median(cpu) * 1e-3) * 1e-9};
}

double linear_gflops(std::int64_t n, int reps) {
  torch::NoGradGuard no_grad;
  auto gen = make_generator(5);
  auto x = torch::randn({n, n}, gen), w = torch::randn({n, n}, gen), b = torch::randn({n}, gen);
  detail::LinearKernel kernel;
  std::vector<double> ms;
  for (int i = 0; i < reps + 2; ++i) {
    const double c0 = process_cpu_ms();
    auto y = linear(x, w, b, &kernel);
    if (i >= 2) ms.push_back(process_cpu_ms() - c0);
  }
  std::sort(ms.begin(), ms.end());
  const double med = ms[ms.size() / 2];
  return 2.0 * static_cast<double>(n * n * n) / (med * 1e-3) / 1e9;
}

}  // namespace dplan::model
