#include "dplan/guidance/drivable_sdf.hpp"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "dplan/scenario/map_elements.hpp"

namespace dplan::guidance {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Felzenszwalb & Huttenlocher's 1-d squared distance transform of f (n values) in place.
void edt_1d(std::vector<double>& f, std::vector<double>& d, std::vector<int>& v,
            std::vector<double>& z) {
  const int n = static_cast<int>(f.size());
  int k = 0;
  v[0] = 0;
  z[0] = -kInf;
  z[1] = kInf;
  int first = -1;
  for (int q = 0; q < n; ++q) {
    if (f[static_cast<std::size_t>(q)] < kInf) {
      first = q;
      break;
    }
  }
  if (first < 0) return;  // nothing to measure from: stays infinite
  v[0] = first;
  for (int q = first + 1; q < n; ++q) {
    const double fq = f[static_cast<std::size_t>(q)];
    if (!(fq < kInf)) continue;
    double s = 0.0;
    while (true) {
      const int p = v[static_cast<std::size_t>(k)];
      s = ((fq + q * q) - (f[static_cast<std::size_t>(p)] + p * p)) / (2.0 * (q - p));
      if (s <= z[static_cast<std::size_t>(k)] && k > 0) {
        --k;
        continue;
      }
      break;
    }
    ++k;
    v[static_cast<std::size_t>(k)] = q;
    z[static_cast<std::size_t>(k)] = s;
    z[static_cast<std::size_t>(k) + 1] = kInf;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (z[static_cast<std::size_t>(k) + 1] < q) ++k;
    const int p = v[static_cast<std::size_t>(k)];
    d[static_cast<std::size_t>(q)] = (q - p) * (q - p) + f[static_cast<std::size_t>(p)];
  }
  f.swap(d);
}

// Squared distance (in nodes^2) of every node to the nearest node where `feature` is set.
std::vector<double> edt_2d(const std::vector<std::uint8_t>& feature, std::int64_t w,
                           std::int64_t h) {
  std::vector<double> g(feature.size());
  for (std::size_t i = 0; i < feature.size(); ++i) g[i] = feature[i] ? 0.0 : kInf;
  const auto n = static_cast<std::size_t>(std::max(w, h));
  std::vector<double> f(n), d(n), z(n + 1);
  std::vector<int> v(n);
  for (std::int64_t i = 0; i < w; ++i) {  // columns
    f.assign(static_cast<std::size_t>(h), 0.0);
    d.assign(static_cast<std::size_t>(h), 0.0);
    for (std::int64_t j = 0; j < h; ++j)
      f[static_cast<std::size_t>(j)] = g[static_cast<std::size_t>(j * w + i)];
    edt_1d(f, d, v, z);
    for (std::int64_t j = 0; j < h; ++j)
      g[static_cast<std::size_t>(j * w + i)] = f[static_cast<std::size_t>(j)];
  }
  for (std::int64_t j = 0; j < h; ++j) {  // rows
    f.assign(g.begin() + j * w, g.begin() + (j + 1) * w);
    d.assign(static_cast<std::size_t>(w), 0.0);
    edt_1d(f, d, v, z);
    std::copy(f.begin(), f.end(), g.begin() + j * w);
  }
  return g;
}

// Fills the nodes of row j inside one ring set (outer + holes, even-odd) into `mask`.
void fill_polygon(const geometry::Polygon& poly, const SdfGrid& g,
                  std::vector<std::uint8_t>& mask) {
  if (poly.empty()) return;
  double y_lo = kInf, y_hi = -kInf, x_lo = kInf, x_hi = -kInf;
  for (const auto& p : poly.outer) {
    y_lo = std::min(y_lo, p.y);
    y_hi = std::max(y_hi, p.y);
    x_lo = std::min(x_lo, p.x);
    x_hi = std::max(x_hi, p.x);
  }
  const double res = g.resolution_m;
  const double x_max = g.x_min_m + static_cast<double>(g.width - 1) * res;
  const double y_max = g.y_min_m + static_cast<double>(g.height - 1) * res;
  if (y_hi < g.y_min_m || y_lo > y_max || x_hi < g.x_min_m || x_lo > x_max) return;
  const auto j0 =
      std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil((y_lo - g.y_min_m) / res)));
  const auto j1 = std::min<std::int64_t>(
      g.height - 1, static_cast<std::int64_t>(std::floor((y_hi - g.y_min_m) / res)));
  std::vector<double> xs;
  auto crossings = [&](const std::vector<geometry::Vec2>& ring, double y) {
    const std::size_t n = ring.size();
    for (std::size_t a = 0; a < n; ++a) {
      const auto& p = ring[a];
      const auto& q = ring[(a + 1) % n];
      // Half-open rule: an edge counts when y lies in [min, max) of its end points.
      if ((p.y <= y && q.y > y) || (q.y <= y && p.y > y)) {
        xs.push_back(p.x + (y - p.y) * (q.x - p.x) / (q.y - p.y));
      }
    }
  };
  for (std::int64_t j = j0; j <= j1; ++j) {
    const double y = g.y_min_m + static_cast<double>(j) * res;
    xs.clear();
    crossings(poly.outer, y);
    for (const auto& hole : poly.holes) crossings(hole, y);
    std::sort(xs.begin(), xs.end());
    for (std::size_t c = 0; c + 1 < xs.size(); c += 2) {
      const auto i0 = std::max<std::int64_t>(
          0, static_cast<std::int64_t>(std::ceil((xs[c] - g.x_min_m) / res)));
      const auto i1 = std::min<std::int64_t>(
          g.width - 1, static_cast<std::int64_t>(std::floor((xs[c + 1] - g.x_min_m) / res)));
      for (std::int64_t i = i0; i <= i1; ++i) mask[static_cast<std::size_t>(j * g.width + i)] = 1;
    }
  }
}

}  // namespace

std::vector<std::uint8_t> rasterize(const std::vector<geometry::Polygon>& polygons,
                                    const SdfGrid& grid) {
  grid.validate();
  std::vector<std::uint8_t> mask(static_cast<std::size_t>(grid.width * grid.height), 0);
  for (const auto& p : polygons) fill_polygon(p, grid, mask);
  return mask;
}

torch::Tensor sdf_from_mask(const std::vector<std::uint8_t>& inside, const SdfGrid& grid) {
  grid.validate();
  const auto w = grid.width, h = grid.height;
  TORCH_CHECK(static_cast<std::int64_t>(inside.size()) == w * h, "sdf_from_mask: mask has ",
              inside.size(), " nodes, the grid ", w * h);
  auto out = torch::zeros({h, w}, torch::kDouble);
  const auto count =
      std::count_if(inside.begin(), inside.end(), [](std::uint8_t v) { return v != 0; });
  if (count == 0 || count == static_cast<std::int64_t>(inside.size())) return out;
  std::vector<std::uint8_t> outside(inside.size());
  for (std::size_t i = 0; i < inside.size(); ++i) outside[i] = inside[i] ? 0 : 1;
  const auto to_inside = edt_2d(inside, w, h);
  const auto to_outside = edt_2d(outside, w, h);
  const double res = grid.resolution_m;
  auto* o = out.data_ptr<double>();
  for (std::size_t i = 0; i < inside.size(); ++i) {
    o[i] =
        inside[i] ? -(std::sqrt(to_outside[i]) - 0.5) * res : (std::sqrt(to_inside[i]) - 0.5) * res;
  }
  return out;
}

torch::Tensor drivable_sdf(const scenario::Map& map, const geometry::Pose2& ego_pose,
                           const SdfGrid& grid) {
  grid.validate();
  std::vector<geometry::Polygon> local;
  auto add = [&](const geometry::Polygon& p) {
    if (p.empty()) return;
    geometry::Polygon q;
    q.outer.reserve(p.outer.size());
    for (const auto& v : p.outer) q.outer.push_back(ego_pose.to_local(v));
    for (const auto& hole : p.holes) {
      std::vector<geometry::Vec2> ring;
      ring.reserve(hole.size());
      for (const auto& v : hole) ring.push_back(ego_pose.to_local(v));
      q.holes.push_back(std::move(ring));
    }
    local.push_back(std::move(q));
  };
  const auto& d = map.data();
  for (const auto& l : d.lanes) add(l.polygon);
  for (const auto& l : d.lane_connectors) add(l.polygon);
  for (const auto& a : d.drivable_areas) add(a.polygon);
  return sdf_from_mask(rasterize(local, grid), grid);
}

torch::Tensor sdf_lookup(const torch::Tensor& sdf, const SdfGrid& g, const torch::Tensor& points) {
  TORCH_CHECK(sdf.dim() == 3 && sdf.size(1) == g.height && sdf.size(2) == g.width,
              "sdf_lookup: sdf must be [R, ", g.height, ", ", g.width, "], got ", sdf.sizes());
  TORCH_CHECK(points.dim() == 3 && points.size(0) == sdf.size(0) && points.size(2) == 2,
              "sdf_lookup: points must be [", sdf.size(0), ", M, 2], got ", points.sizes());
  const auto r = sdf.size(0), m = points.size(1), w = g.width, h = g.height;
  auto field = sdf.to(points.options()).detach().reshape({r, h * w});
  // Continuous node coordinates, clamped to the grid (the border is read beyond it).
  auto gx =
      ((points.select(-1, 0) - g.x_min_m) / g.resolution_m).clamp(0.0, static_cast<double>(w - 1));
  auto gy =
      ((points.select(-1, 1) - g.y_min_m) / g.resolution_m).clamp(0.0, static_cast<double>(h - 1));
  auto ix = gx.detach().floor().clamp(0, static_cast<double>(w - 2)).to(torch::kLong);
  auto iy = gy.detach().floor().clamp(0, static_cast<double>(h - 2)).to(torch::kLong);
  auto fx = gx - ix.to(gx.dtype()), fy = gy - iy.to(gy.dtype());
  auto at = [&](const torch::Tensor& jy, const torch::Tensor& jx) {
    return field.gather(1, (jy * w + jx).reshape({r, m}));
  };
  auto v00 = at(iy, ix), v01 = at(iy, ix + 1), v10 = at(iy + 1, ix), v11 = at(iy + 1, ix + 1);
  return (1 - fy) * ((1 - fx) * v00 + fx * v01) + fy * ((1 - fx) * v10 + fx * v11);
}

}  // namespace dplan::guidance
