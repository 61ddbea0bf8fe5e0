// Stage 2 `gradient`: the CORDIC against std::atan2 / std::hypot over the whole input domain the
// gradient stage can produce (Ix, Iy in [-8192, 8192] Q13, every pair), beside thesis Table 5.7.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <cmath>
#include <cstdio>
#include <thread>
#include <string>
#include <vector>

#include "ravven_tag/cordic.h"
#include "ravven_tag/fixed_point.h"
#include "ravven_tag/simd.h"
#include "support/simd_targets.h"

using namespace ravven_tag;

RAVVEN_TEST_EVERY_SIMD_TARGET();  // every test, once per compiled SIMD target

namespace {

struct ErrorStats {
  double max_angle = 0, sum_angle = 0, sum_angle_sq = 0;
  int worst_ix = 0, worst_iy = 0;
  double max_mag_abs_lsb = 0;   // |mag - hypot| in Q13 LSB
  double max_mag_rel = 0;       // relative, for |v| >= 0.03 (246 LSB; thesis 5.3.2.2)
  double sum_mag_rel = 0;
  long n = 0, n_rel = 0;
  int min_theta = 0, max_theta = 0, max_mag = 0;

  void merge(const ErrorStats& o) {
    if (o.max_angle > max_angle) { max_angle = o.max_angle; worst_ix = o.worst_ix; worst_iy = o.worst_iy; }
    sum_angle += o.sum_angle;
    sum_angle_sq += o.sum_angle_sq;
    max_mag_abs_lsb = std::max(max_mag_abs_lsb, o.max_mag_abs_lsb);
    max_mag_rel = std::max(max_mag_rel, o.max_mag_rel);
    sum_mag_rel += o.sum_mag_rel;
    n += o.n;
    n_rel += o.n_rel;
    min_theta = std::min(min_theta, o.min_theta);
    max_theta = std::max(max_theta, o.max_theta);
    max_mag = std::max(max_mag, o.max_mag);
  }
};

// Angular distance on the circle (the CORDIC answers +pi where atan2 may answer -pi + eps).
double angleError(double a, double b) {
  double e = std::fabs(a - b);
  if (e > M_PI) e = 2 * M_PI - e;
  return e;
}

template <typename F>
ErrorStats sweep(F cordic, int lim, int step) {
  const int nthreads = 2;
  std::vector<ErrorStats> part(nthreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < nthreads; ++t) {
    threads.emplace_back([&, t] {
      ErrorStats s;
      for (int iy = -lim + t * step; iy <= lim; iy += nthreads * step) {
        for (int ix = -lim; ix <= lim; ix += step) {
          if (ix == 0 && iy == 0) continue;
          const CordicResult r = cordic(iy, ix);
          const double a = q13ToDouble(r.theta_q13);
          const double e = angleError(a, std::atan2(static_cast<double>(iy), static_cast<double>(ix)));
          if (e > s.max_angle) { s.max_angle = e; s.worst_ix = ix; s.worst_iy = iy; }
          s.sum_angle += e;
          s.sum_angle_sq += e * e;
          const double truth = std::hypot(static_cast<double>(ix), static_cast<double>(iy));
          const double em = std::fabs(r.magnitude_q13 - truth);
          s.max_mag_abs_lsb = std::max(s.max_mag_abs_lsb, em);
          if (truth >= 0.03 * kQ13One) {
            s.max_mag_rel = std::max(s.max_mag_rel, em / truth);
            s.sum_mag_rel += em / truth;
            ++s.n_rel;
          }
          s.min_theta = std::min(s.min_theta, r.theta_q13);
          s.max_theta = std::max(s.max_theta, r.theta_q13);
          s.max_mag = std::max(s.max_mag, r.magnitude_q13);
          ++s.n;
        }
      }
      part[t] = s;
    });
  }
  for (auto& th : threads) th.join();
  ErrorStats all;
  for (const auto& p : part) all.merge(p);
  return all;
}

#ifdef RAVVEN_SANITIZED
constexpr int kStep = 7;  // sanitizer build: every 7th value per axis (5.5 M pairs)
#else
constexpr int kStep = 1;  // exhaustive: all 16385^2 - 1 pairs
#endif

}  // namespace

TEST(Cordic, LutIsAtanOfPowersOfTwoInQ13) {
  EXPECT_EQ(kCordicLutQ13[1], std::lround(M_PI / 2 * kQ13One));
  for (int k = 2; k <= 12; ++k) {
    EXPECT_EQ(kCordicLutQ13[k], std::lround(std::atan(std::ldexp(1.0, -(k - 2))) * kQ13One)) << k;
  }
  double k_gain = 1;
  for (int i = 0; i < kCordicIterations; ++i) k_gain /= std::sqrt(1 + std::ldexp(1.0, -2 * i));
  EXPECT_EQ(kCordicGainQ17, std::lround(k_gain * (1 << kCordicGainFracBits)));
}

TEST(Cordic, ZeroSpecialCase) {
  const CordicResult r = cordicAtan2(0, 0);
  EXPECT_EQ(r.magnitude_q13, 0);
  EXPECT_EQ(r.theta_q13, 0);
}

TEST(Cordic, AxesAndQuadrants) {
  EXPECT_NEAR(q13ToDouble(cordicAtan2(0, 8192).theta_q13), 0.0, 1.2e-3);
  EXPECT_NEAR(q13ToDouble(cordicAtan2(8192, 0).theta_q13), M_PI / 2, 1.2e-3);
  EXPECT_NEAR(q13ToDouble(cordicAtan2(-8192, 0).theta_q13), -M_PI / 2, 1.2e-3);
  EXPECT_NEAR(std::fabs(q13ToDouble(cordicAtan2(0, -8192).theta_q13)), M_PI, 1.2e-3);
  EXPECT_NEAR(q13ToDouble(cordicAtan2(1, -2).theta_q13), std::atan2(1.0, -2.0), 1.2e-3);
  EXPECT_NEAR(cordicAtan2(4096, 4096).magnitude_q13, std::hypot(4096.0, 4096.0), 1.0);
}

// The whole domain, exhaustively: the acceptance test of the issue.
TEST(Cordic, ExhaustiveOverGradientDomain) {
  RAVVEN_NOT_A_KERNEL_TEST();
  const ErrorStats s = sweep(cordicAtan2, kQ13One, kStep);
  const double rms = std::sqrt(s.sum_angle_sq / s.n);
  std::printf(
      "[cordic] %ld input pairs (Ix, Iy in [-8192, 8192], step %d)\n"
      "[cordic]                 this model      thesis Table 5.7\n"
      "[cordic] angle max err   %.4e rad   1.1891e-03 rad\n"
      "[cordic] angle mean err  %.4e rad   (MSR 5.8047e-04)\n"
      "[cordic] angle rms err   %.4e rad\n"
      "[cordic] worst angle at  (Ix, Iy) = (%d, %d)\n"
      "[cordic] mag max abs err %.3f LSB (%.3e)\n"
      "[cordic] mag max rel err %.4e (|v| >= 0.03)   5.0516e-02\n"
      "[cordic] mag mean rel    %.4e\n"
      "[cordic] theta range     [%d, %d] Q13 (pi = %d), max magnitude %d\n",
      s.n, kStep, s.max_angle, s.sum_angle / s.n, rms, s.worst_ix, s.worst_iy, s.max_mag_abs_lsb,
      s.max_mag_abs_lsb / kQ13One, s.max_mag_rel, s.sum_mag_rel / s.n_rel, s.min_theta, s.max_theta,
      kQ13Pi, s.max_mag);
  RecordProperty("angle_max_err", std::to_string(s.max_angle));
  RecordProperty("angle_mean_err", std::to_string(s.sum_angle / s.n));
  RecordProperty("mag_max_abs_err_lsb", std::to_string(s.max_mag_abs_lsb));
  EXPECT_LE(s.max_angle, 1.2e-3);
  EXPECT_GE(s.min_theta, -kQ13Pi);
  EXPECT_LE(s.max_theta, kQ13Pi);
  // Magnitude (measured: 1.315 LSB max, 2.04e-3 relative at |v| = 0.03; the output rounding alone
  // is 0.5 LSB, the rest is truncation in the 2..15 guard bits of the registers): bound 1.5 LSB
  // absolute everywhere, 0.25% relative above 0.03 (thesis Table 5.7: 5.05e-2).
  EXPECT_LE(s.max_mag_abs_lsb, 1.5);
  EXPECT_LE(s.max_mag_rel, 2.5e-3);
  EXPECT_LE(s.max_mag, 32767);
}

// The vectorized row kernel used by the gradient stage equals the scalar model on every pair.
TEST(Cordic, RowKernelBitIdenticalOverGradientDomain) {
  std::vector<int32_t> ix(2 * kQ13One + 1), iy(ix.size());
  std::vector<int16_t> mag(ix.size()), th(ix.size());
  for (std::size_t i = 0; i < ix.size(); ++i) ix[i] = static_cast<int32_t>(i) - kQ13One;
  long mismatches = 0;
  for (int y = -kQ13One; y <= kQ13One; y += kStep) {
    std::fill(iy.begin(), iy.end(), y);
    cordicRow(ix.data(), iy.data(), static_cast<int>(ix.size()), mag.data(), th.data());
    for (std::size_t i = 0; i < ix.size(); i += kStep) {
      const CordicResult r = cordicAtan2(y, ix[i]);
      if (r.magnitude_q13 != mag[i] || r.theta_q13 != th[i]) {
        if (++mismatches < 5) ADD_FAILURE() << "(" << ix[i] << ", " << y << "): row " << mag[i] << "/" << th[i]
                                            << " scalar " << r.magnitude_q13 << "/" << r.theta_q13;
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
  // Also the largest inputs of the documented domain.
  const int32_t edge[] = {kCordicRowMaxAbs, -kCordicRowMaxAbs, 12345, -9000, 1, -1, 0};
  for (int32_t a : edge)
    for (int32_t b : edge) {
      int16_t m = 0, t = 0;
      cordicRow(&a, &b, 1, &m, &t);
      const CordicResult r = cordicAtan2(b, a);
      EXPECT_EQ(m, r.magnitude_q13) << a << "," << b;
      EXPECT_EQ(t, r.theta_q13) << a << "," << b;
    }
}

// The row kernel over the rest of its domain (8192 < max(|x|, |y|) <= kCordicRowMaxAbs), where
// the SSE2 kernel's int16 form (max < 2^14) and its int32 form (any lane at 2^14) take turns:
// rows of every x at a step of y, and rows that mix both kinds of lanes in one group of 8.
TEST(Cordic, RowKernelBitIdenticalOverRowDomain) {
  std::vector<int32_t> ix(2 * kCordicRowMaxAbs + 1), iy(ix.size());
  std::vector<int16_t> mag(ix.size()), th(ix.size());
  long mismatches = 0;
  auto check = [&](const char* what) {
    cordicRow(ix.data(), iy.data(), static_cast<int>(ix.size()), mag.data(), th.data());
    for (std::size_t i = 0; i < ix.size(); ++i) {
      const CordicResult r = cordicAtan2(iy[i], ix[i]);
      if (r.magnitude_q13 != mag[i] || r.theta_q13 != th[i]) {
        if (++mismatches < 5) ADD_FAILURE() << what << " (" << ix[i] << ", " << iy[i] << "): row " << mag[i] << "/"
                                            << th[i] << " scalar " << r.magnitude_q13 << "/" << r.theta_q13;
      }
    }
  };
  for (std::size_t i = 0; i < ix.size(); ++i) ix[i] = static_cast<int32_t>(i) - kCordicRowMaxAbs;
  for (int y = -kCordicRowMaxAbs; y <= kCordicRowMaxAbs; y += 127) {
    std::fill(iy.begin(), iy.end(), y);
    check("row");
  }
  uint32_t state = 12345;
  auto next = [&state]() {
    state = state * 1664525u + 1013904223u;
    return static_cast<int32_t>(state >> 8) % (2 * kCordicRowMaxAbs + 1) - kCordicRowMaxAbs;
  };
  for (int round = 0; round < 40; ++round) {
    for (std::size_t i = 0; i < ix.size(); ++i) {
      ix[i] = next();
      iy[i] = next();
      if (i % 8 == static_cast<std::size_t>(round % 8) && round % 3 == 0) ix[i] = (i & 16) ? kCordicRowMaxAbs : -kCordicRowMaxAbs;
      if (round % 3 == 1) {  // small values, now and then a lane at the edge of the domain
        ix[i] /= 64;
        iy[i] /= 64;
        if (i % 29 == 0) iy[i] = kCordicRowMaxAbs;
      }
    }
    check("mixed");
  }
  EXPECT_EQ(mismatches, 0);
}

// The table of small inputs is the model, entry for entry.
TEST(Cordic, SmallTableIsTheModel) {
  RAVVEN_NOT_A_KERNEL_TEST();
  const uint32_t* t = cordicSmallTable();
  const int side = 2 * kCordicSmallMax + 1;
  long mismatches = 0;
  for (int iy = -kCordicSmallMax; iy <= kCordicSmallMax; ++iy)
    for (int ix = -kCordicSmallMax; ix <= kCordicSmallMax; ++ix) {
      const uint32_t v = t[(iy + kCordicSmallMax) * side + ix + kCordicSmallMax];
      const CordicResult r = cordicAtan2(iy, ix);
      if (static_cast<int16_t>(v & 0xFFFFu) != r.magnitude_q13 || static_cast<int16_t>(v >> 16) != r.theta_q13) ++mismatches;
    }
  EXPECT_EQ(mismatches, 0);
}

// The CORDIC of three rows' central differences (cordicDifferenceRow) against the scalar model of
// those differences: rows of the pipeline's domain (smoothed values in [0, 1]), of small values,
// of the whole int16 range (differences that saturate in 16 bits, where it must stop), rows of
// the pipeline's domain with one far lane now and then, and rows whose differences go up to the
// small-input table's edge and now and then past it (groups looked up and rotated in turn). It does whole groups from the start and
// stops only at a group with a difference of 2^14 or more.
TEST(Cordic, DifferenceRowBitIdenticalToTheModel) {
  const int w = 1003;
  std::vector<int16_t> up(w), mid(w), dn(w), mag(w), th(w);
  uint32_t state = 777;
  auto next = [&state]() {
    state = state * 1664525u + 1013904223u;
    return state >> 8;
  };
  long checked = 0, mismatches = 0;
  bool some_full_row = false;
  for (int round = 0; round < 500; ++round) {
    const int kind = round % 5;
    for (int x = 0; x < w; ++x) {
      for (int16_t* r : {&up[x], &mid[x], &dn[x]}) {
        if (kind == 0 || kind == 3) *r = static_cast<int16_t>(next() % (kQ13One + 1));
        else if (kind == 1) *r = static_cast<int16_t>(4000 + next() % 9);
        else if (kind == 4)  // differences up to the table's edge, now and then past it
          *r = static_cast<int16_t>(4000 + next() % (kCordicSmallMax + 1) + (next() % 97 == 0 ? 60 : 0));
        else *r = static_cast<int16_t>(static_cast<int32_t>(next() % 65536) - 32768);
      }
    }
    const int far = 1 + static_cast<int>(next() % (w - 2));
    if (kind == 3) mid[far] = static_cast<int16_t>(round % 8 == 3 ? -32768 : 32767);
    std::fill(mag.begin(), mag.end(), int16_t{-1});
    const int n = w - 2;
    const int done = cordicDifferenceRow(up.data() + 1, mid.data() + 1, dn.data() + 1, n, mag.data() + 1, th.data() + 1);
    ASSERT_GE(done, 0);
    ASSERT_LE(done, n);
    ASSERT_TRUE(done % 8 == 0 || done == n) << done;
    int32_t first_far = n;  // the first pixel whose difference is 2^14 or more
    for (int i = 0; i < n; ++i) {
      const int x = i + 1;
      const int32_t dx = mid[x + 1] - mid[x - 1], dy = dn[x] - up[x];
      if (std::max(std::abs(dx), std::abs(dy)) >= (1 << 14)) {
        first_far = std::min(first_far, i);
        continue;
      }
      if (i >= done) continue;
      ++checked;
      const CordicResult r = cordicAtan2(dy, dx);
      if (r.magnitude_q13 != mag[x] || r.theta_q13 != th[x]) {
        if (++mismatches < 5) ADD_FAILURE() << "round " << round << " x " << x << " (" << dx << ", " << dy << "): row "
                                            << mag[x] << "/" << th[x] << " scalar " << r.magnitude_q13 << "/" << r.theta_q13;
      }
    }
    EXPECT_LE(done, first_far) << "round " << round;  // never a group with a far lane
    if (done > 0) {  // it stops at the first such group
      EXPECT_GT(done + 16, std::min(first_far, n)) << "round " << round;
    }
    for (int x = 1 + done; x < w - 1; ++x) ASSERT_EQ(mag[x], -1) << "wrote beyond what it did, round " << round;
    if (done > 0 && first_far == n) some_full_row = true;
  }
  EXPECT_EQ(mismatches, 0);
  const std::string target = currentSimdTarget().name;
  if (target == "SSE2" || target == "SSSE3" || target == "SSE4" || target == "AVX2" || target == "AVX3") {
    EXPECT_TRUE(some_full_row) << "the int16 form did not run on " << target;
    EXPECT_GT(checked, 0);
  }
}

// The value ranges the SSE2 row kernel (kernels_sse2.h, cordic8 and cordic8Narrow) relies on to
// run part of the iterations on int16 lanes: the scalar model's registers after the normalizing
// shift, over the whole gradient domain (and, at a step, the rest of the row domain).
TEST(Cordic, RowKernelIterationRanges) {
  RAVVEN_NOT_A_KERNEL_TEST();
  int32_t max_y[kCordicIterations + 1] = {}, max_x[kCordicIterations + 1] = {};
  int32_t max_tail_sum = 0;  // the sum of |y >> sh| over the iterations sh >= 3
  long odd = 0;              // values the narrow kernel halves exactly (must be even)
  auto run = [&](int32_t ix, int32_t iy) {
    if (ix == 0 && iy == 0) return;
    const int32_t m = std::max(std::abs(ix), std::abs(iy));
    const int s = (kCordicNormBits - 1) - (31 - __builtin_clz(static_cast<uint32_t>(m)));
    const int32_t x = ix * (1 << s), y = iy * (1 << s);
    int32_t xo = y < 0 ? -y : y;
    int32_t yo = y < 0 ? x : -x;
    int32_t tail = 0;
    for (int sh = 0; sh < kCordicIterations; ++sh) {
      const int32_t dy = yo < 0 ? -(yo >> sh) : (yo >> sh);
      const int32_t xn = xo + dy;
      const int32_t yn = yo - (yo < 0 ? -(xo >> sh) : (xo >> sh));
      if (sh >= 3) tail += dy;
      xo = xn;
      yo = yn;
      max_y[sh + 1] = std::max(max_y[sh + 1], std::abs(yo));
      max_x[sh + 1] = std::max(max_x[sh + 1], xo);
      // With m < 2^14 the narrow kernel carries v / 2: x1, y1 multiples of 4, x2, y2 even.
      if (m < (1 << 14) && sh < 2 && ((xo | yo) & (sh == 0 ? 3 : 1)) != 0) ++odd;
    }
    max_tail_sum = std::max(max_tail_sum, tail);
  };
  for (int iy = -kQ13One; iy <= kQ13One; iy += kStep)
    for (int ix = -kQ13One; ix <= kQ13One; ix += kStep) run(ix, iy);
  for (int iy = -(kCordicRowMaxAbs - 1); iy < kCordicRowMaxAbs; iy += 3 * kStep)
    for (int ix = -(kCordicRowMaxAbs - 1); ix < kCordicRowMaxAbs; ix += 3 * kStep)
      if (std::max(std::abs(ix), std::abs(iy)) > kQ13One) run(ix, iy);
  std::printf("[cordic] register ranges: |y| <= %d, %d, %d after 1, 2, 3 iterations; x <= %d after 2, %d after 3, "
              "%d at the end; tail sum %d\n",
              max_y[1], max_y[2], max_y[3], max_x[2], max_x[3], max_x[kCordicIterations], max_tail_sum);
  EXPECT_LE(max_y[1], 65532);
  EXPECT_LE(max_y[2], 65532);
  EXPECT_LE(max_y[3], 32766);          // int16 from iteration 3 on
  for (int k = 4; k <= kCordicIterations; ++k) EXPECT_LE(max_y[k], max_y[3]);
  EXPECT_LE(max_x[2], 2 * 65532);      // x2 / 2 fits uint16
  EXPECT_LE(max_x[3] >> 3, 32767);     // H
  EXPECT_LE(max_x[kCordicIterations] >> 3, 32767);
  EXPECT_LT(max_x[kCordicIterations], 1 << 18);
  EXPECT_LE(max_tail_sum + 6 + 16383, 32767);  // xl stays a non-negative int16
  EXPECT_EQ(odd, 0);
}

// Why the normalizing shift exists: the thesis datapath fed the Q13 gradient in directly.
TEST(Cordic, ThesisDatapathFailsOnSmallGradients) {
  RAVVEN_NOT_A_KERNEL_TEST();
  const CordicResult faithful = cordicAtan2Unnormalized(1, -2);
  const double e_faithful = angleError(q13ToDouble(faithful.theta_q13), std::atan2(1.0, -2.0));
  const double e_ours = angleError(q13ToDouble(cordicAtan2(1, -2).theta_q13), std::atan2(1.0, -2.0));
  const ErrorStats s = sweep(cordicAtan2Unnormalized, 512, 1);
  std::printf("[cordic] thesis datapath (no normalizing shift), |Ix|,|Iy| <= 512: max angle err %.4e rad at (%d, %d)\n",
              s.max_angle, s.worst_ix, s.worst_iy);
  EXPECT_GT(e_faithful, 0.1);
  EXPECT_LE(e_ours, 1.2e-3);
  // On large gradients (|v| ~ 1) both agree to the LUT's precision.
  const CordicResult a = cordicAtan2Unnormalized(5000, 6000), b = cordicAtan2(5000, 6000);
  EXPECT_NEAR(a.theta_q13, b.theta_q13, 4);
}

TEST(Cordic, OutOfDomainInputsAreDefined) {
  const int big[] = {32767, -32767, 40000, -40000, 1 << 29, -(1 << 29), 2147483647, -2147483647 - 1};
  for (int x : big) {
    for (int y : big) {
      const CordicResult r = cordicAtan2(y, x);
      EXPECT_GE(r.theta_q13, -kQ13Pi);
      EXPECT_LE(r.theta_q13, kQ13Pi);
      EXPECT_GE(r.magnitude_q13, 0);
    }
  }
}
