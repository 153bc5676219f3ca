// Savitzky-Golay filter against values computed from the least-squares formula. The expected
// arrays come from tests/unit/metrics/savgol_reference.py (numpy only: scipy's savgol_coeffs via
// lstsq and convolve1d's centring for the interior, np.polyfit/np.polyder/np.polyval for the
// edges), run with /usr/bin/python3 and numpy 1.24.2.
#include "dplan/metrics/savgol.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "dplan/core/error.hpp"

namespace dplan::metrics {
namespace {

// x_i = sin(0.3 i) + 0.05 i^2 + (0.2 if i % 3 == 0 else -0.1), i = 0 .. 19
std::vector<double> input() {
  std::vector<double> x;
  for (int i = 0; i < 20; ++i)
    x.push_back(std::sin(0.3 * i) + 0.05 * i * i + (i % 3 == 0 ? 0.2 : -0.1));
  return x;
}

void expect_near_all(const std::vector<double>& got, const std::vector<double>& want, double tol) {
  ASSERT_EQ(got.size(), want.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_NEAR(got[i], want[i], tol * std::max(1.0, std::abs(want[i]))) << "index " << i;
  }
}

TEST(SavgolFilter, EvenWindowEightHasTheHalfSampleShiftAndEdgeFits) {
  const std::vector<double> want{
      0.062394192577677338, 0.41162751716411372, 0.80072502087091713, 1.2296867036980881,
      2.0136448060992347,   2.4877851854781947,  3.0202855091678482,  3.617175322222006,
      4.1512273546969753,   4.7826357423274359,  5.5353929739130638,  6.2951467137497144,
      7.2287279427744693,   8.3599350563365178,  9.5674080244182171,  11.004782509242494,
      11.790338578018043,   13.505626362432904,  15.413148342666116,  17.512904518717676};
  expect_near_all(savgol_filter(input(), 8, 2), want, 1e-12);
}

TEST(SavgolFilter, FirstDerivativeWindowFifteen) {
  const std::vector<double> want{
      2.8056990403355098, 3.2716592514238609, 3.7376194625122126, 4.2035796736005642,
      4.6695398846889153, 5.1355000957772674, 5.6014603068656186, 6.0674205179539058,
      6.7696652864093565, 7.4258832810348281, 8.2227124340504218, 9.3342303016726085,
      10.43861750581657,  11.708785212432151, 12.978952919047604, 14.249120625663055,
      15.519288332278508, 16.78945603889396,  18.059623745509413, 19.329791452124862};
  expect_near_all(savgol_filter(input(), 15, 2, 1, 0.1), want, 1e-11);
}

TEST(SavgolFilter, YawRateAndYawAccelerationWindows) {
  const std::vector<double> rate{
      2.1777531353132886, 3.1148190051069427, 4.0518848749005993, 4.7713461724576254,
      5.3325783919428975, 4.9015734589537576, 5.3525625692126786, 5.8613853369325177,
      5.5987152679483145, 6.4237467059244908, 7.4789071779309344, 7.8860674698096949,
      9.4445879740123893, 11.231375823837594, 12.302947710436928, 14.399314117290263,
      16.549338005052601, 17.777089271414816, 20.011556615017383, 22.24602395862};
  expect_near_all(savgol_filter(input(), 5, 2, 1, 0.1), rate, 1e-11);
  const std::vector<double> accel{
      103.72809069444249, 56.549374696189467,  9.3706586979365341,  -5.3900713155206006,
      6.1725734340067078, 5.6027980357025768,  -7.0485011710366905, 6.7717169849809977,
      8.4059952841587631, -2.2916514866775799, 13.057303890032472,  15.65884665173121,
      5.2805887315639666, 20.272527292281097,  21.872538820212128,  9.9376990508028484,
      22.957049967504872, 22.344673436025687,  -23.653109938586109, -69.650893313197884};
  expect_near_all(savgol_filter(input(), 5, 3, 2, 0.1), accel, 1e-10);
}

TEST(SavgolFilter, OddWindowSmoothing) {
  const std::vector<double> want{
      0.11852241810406536, 0.39291810865531884, 0.74459679534453116, 1.1735584781717039,
      1.7574864831123391,  2.2727229870589363,  2.7134406074046429,  3.3388874689322732,
      3.9017705750974736,  4.4188045207453914,  5.1692184271334183,  5.9213544703077119,
      6.7018199504178213,  7.7931105408375556,  8.9599170251695526,  10.218603534572123,
      11.835745788659379,  13.551033573074232,  15.42828407954657,   17.467497308076382};
  expect_near_all(savgol_filter(input(), 7, 2), want, 1e-12);
}

TEST(SavgolFilter, WindowEqualToLengthIsOneFitOverEverything) {
  std::vector<double> x = input();
  x.resize(6);
  expect_near_all(savgol_filter(x, 6, 2),
                  {0.093669354405450794, 0.40782994687448793, 0.7744204717828691,
                   1.1934409291305943, 1.6648913189176637, 2.1887716411440774},
                  1e-12);
  x.resize(5);
  expect_near_all(savgol_filter(x, 5, 3, 1, 0.1),
                  {-4.5845294911029724, 3.4293437784286267, 6.7253454481349433, 5.3034755180159205,
                   -0.83626601192838768},
                  1e-11);
}

TEST(SavgolFilter, PolynomialsOfTheFitOrderPassThroughExactly) {
  // A quadratic is reproduced exactly; with the even window the interior is evaluated half a
  // sample later (i + 0.5), the edges at their own samples.
  std::vector<double> x;
  for (int i = 0; i < 12; ++i) x.push_back(i * i);
  const auto y = savgol_filter(x, 8, 2);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(y[i], i * i, 1e-10);
  for (int i = 4; i < 8; ++i) EXPECT_NEAR(y[i], (i + 0.5) * (i + 0.5), 1e-10);
  for (int i = 8; i < 12; ++i) EXPECT_NEAR(y[i], i * i, 1e-10);
  // Derivative of 3 t^2 sampled every 0.5: 6 t.
  std::vector<double> q;
  for (int i = 0; i < 9; ++i) q.push_back(3.0 * (0.5 * i) * (0.5 * i));
  const auto d = savgol_filter(q, 5, 2, 1, 0.5);
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(d[i], 6.0 * 0.5 * i, 1e-10);
  // deriv > polyorder: zeros.
  for (double v : savgol_filter(q, 5, 2, 3, 0.5)) EXPECT_EQ(v, 0.0);
}

TEST(SavgolFilter, RejectsWhatScipyRejects) {
  EXPECT_THROW(savgol_filter({}, 3, 1), Error);
  EXPECT_THROW(savgol_filter({1, 2, 3}, 3, 3), Error);  // polyorder >= window
  EXPECT_THROW(savgol_filter({1, 2}, 3, 1), Error);     // window > n in mode 'interp'
  EXPECT_THROW(savgol_filter({1, 2, 3}, 0, 0), Error);
  EXPECT_NO_THROW(savgol_filter({1, 2, 3}, 3, 2));
}

TEST(RoundToDecimals, MatchesNumpyRound) {
  EXPECT_EQ(round_to_decimals(1.234567891234, 8), 1.23456789);
  EXPECT_EQ(round_to_decimals(-0.000000004, 8), -0.0);
  EXPECT_EQ(round_to_decimals(2.5, 0), 2.0);  // ties to even, as np.rint
  EXPECT_EQ(round_to_decimals(3.5, 0), 4.0);
}

TEST(PhaseUnwrap, RemovesTwoPiJumps) {
  const double pi = 3.14159265358979323846;
  const std::vector<double> h{pi - 0.1, -pi + 0.1, -pi + 0.3, pi - 0.05};
  const auto u = phase_unwrap(h);
  EXPECT_DOUBLE_EQ(u[0], pi - 0.1);
  EXPECT_NEAR(u[1], pi + 0.1, 1e-12);
  EXPECT_NEAR(u[2], pi + 0.3, 1e-12);
  EXPECT_NEAR(u[3], pi - 0.05, 1e-12);
}

}  // namespace
}  // namespace dplan::metrics
