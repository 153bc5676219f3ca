#include "dplan/features/tensors.hpp"

#include <torch/torch.h>

#include <algorithm>
#include <functional>
#include <numeric>

#include "dplan/core/error.hpp"

namespace dplan::features {

namespace {

using Samples = std::vector<const FeatureSample*>;

torch::Tensor stack_floats(const Samples& ss, const std::vector<float> FeatureSample::*field,
                           std::vector<int64_t> shape) {
  std::vector<int64_t> full{static_cast<int64_t>(ss.size())};
  full.insert(full.end(), shape.begin(), shape.end());
  auto out = torch::empty(full, torch::kFloat32);
  const int64_t per = std::accumulate(shape.begin(), shape.end(), int64_t{1}, std::multiplies<>());
  auto* dst = out.data_ptr<float>();
  for (std::size_t i = 0; i < ss.size(); ++i) {
    const auto& src = ss[i]->*field;
    if (static_cast<int64_t>(src.size()) != per)
      throw Error("stack_samples: inconsistent feature sizes");
    std::copy(src.begin(), src.end(), dst + static_cast<int64_t>(i) * per);
  }
  return out;
}

torch::Tensor stack_masks(const Samples& ss, const std::vector<std::uint8_t> FeatureSample::*field,
                          int64_t rows) {
  auto out = torch::empty({static_cast<int64_t>(ss.size()), rows, 1}, torch::kBool);
  bool* dst = out.data_ptr<bool>();
  for (std::size_t i = 0; i < ss.size(); ++i) {
    const auto& src = ss[i]->*field;
    if (static_cast<int64_t>(src.size()) != rows)
      throw Error("stack_samples: inconsistent mask sizes");
    for (int64_t k = 0; k < rows; ++k)
      dst[static_cast<int64_t>(i) * rows + k] = src[static_cast<std::size_t>(k)] != 0;
  }
  return out;
}

}  // namespace

std::map<std::string, torch::Tensor> stack_samples(const Samples& samples, bool with_futures) {
  const Samples& ss = samples;
  if (ss.empty()) throw Error("stack_samples: no samples");
  const FeatureDims& d = ss.front()->dims;
  for (const FeatureSample* s : ss) {
    if (s->dims != d) throw Error("stack_samples: samples of different sizes");
    if (with_futures && !s->has_future()) throw Error("stack_samples: a sample has no future");
  }
  const auto a = static_cast<int64_t>(d.agent_num);
  const auto t = static_cast<int64_t>(d.time_len);
  const auto l = static_cast<int64_t>(d.lane_num);
  const auto p = static_cast<int64_t>(d.lane_len);
  const auto r = static_cast<int64_t>(d.route_num);
  const auto f = static_cast<int64_t>(d.future_len);
  using S = FeatureSample;
  std::map<std::string, torch::Tensor> m;
  m["ego_current_state"] = stack_floats(ss, &S::ego_current_state, {10});
  m["neighbor_agents_past"] = stack_floats(ss, &S::neighbor_agents_past, {a, t, 11});
  m["static_objects"] =
      stack_floats(ss, &S::static_objects, {static_cast<int64_t>(d.static_num), 10});
  m["lanes"] = stack_floats(ss, &S::lanes, {l, p, 12});
  m["lanes_speed_limit"] = stack_floats(ss, &S::lanes_speed_limit, {l, 1});
  m["lanes_has_speed_limit"] = stack_masks(ss, &S::lanes_has_speed_limit, l);
  m["route_lanes"] = stack_floats(ss, &S::route_lanes, {r, p, 12});
  m["route_lanes_speed_limit"] = stack_floats(ss, &S::route_lanes_speed_limit, {r, 1});
  m["route_lanes_has_speed_limit"] = stack_masks(ss, &S::route_lanes_has_speed_limit, r);
  if (with_futures) {
    m["ego_agent_future"] = stack_floats(ss, &S::ego_agent_future, {f, 3});
    m["neighbor_agents_future"] = stack_floats(ss, &S::neighbor_agents_future, {a, f, 3});
  }
  return m;
}

}  // namespace dplan::features
