// forBands and forChunks (parallel.h) on their helper pool: bands and chunks cover [0, n) exactly once, concurrent and
// nested callers get correct results without deadlock, an exception reaches the caller and
// leaves the pool usable, and a real stage's output does not depend on the thread count.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <set>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <thread>
#include <vector>

#include "ravven_tag/front_end.h"
#include "ravven_tag/kirsch.h"
#include "ravven_tag/parallel.h"
#include "ravven_tag/sim/scene.h"

using namespace ravven_tag;

namespace {

// Sum of i over [0, n) computed with forBands; each band adds its own part.
uint64_t bandSum(int n, int threads) {
  std::atomic<uint64_t> sum{0};
  forBands(n, threads, [&](int begin, int end) {
    uint64_t s = 0;
    for (int i = begin; i < end; ++i) s += static_cast<uint64_t>(i);
    sum += s;
  });
  return sum.load();
}

uint64_t expectedSum(int n) { return n <= 0 ? 0 : static_cast<uint64_t>(n) * static_cast<uint64_t>(n - 1) / 2; }

}  // namespace

TEST(Parallel, BandsCoverTheRangeExactlyOnce) {
  for (int n : {0, 1, 2, 3, 7, 8, 9, 100, 480}) {
    for (int threads = -1; threads <= kMaxThreads + 2; ++threads) {
      for (int rep = 0; rep < 5; ++rep) {
        std::vector<std::atomic<int>> hits(static_cast<std::size_t>(n));
        std::atomic<int> calls{0};
        std::vector<std::pair<int, int>> bands(kMaxThreads + 1, {-1, -1});
        std::atomic<int> slot{0};
        forBands(n, threads, [&](int begin, int end) {
          ++calls;
          const int k = slot++;
          if (k < static_cast<int>(bands.size())) bands[static_cast<std::size_t>(k)] = {begin, end};
          for (int i = begin; i < end; ++i) ++hits[static_cast<std::size_t>(i)];
        });
        const int expected_bands = std::clamp(threads, 1, std::min(kMaxThreads, std::max(1, n)));
        ASSERT_EQ(calls.load(), expected_bands) << "n=" << n << " threads=" << threads;
        for (int i = 0; i < n; ++i) ASSERT_EQ(hits[static_cast<std::size_t>(i)].load(), 1) << "n=" << n << " i=" << i;
        // The bands are the consecutive ranges [n t / T, n (t + 1) / T).
        std::vector<std::pair<int, int>> got(bands.begin(), bands.begin() + expected_bands);
        std::sort(got.begin(), got.end());
        for (int t = 0; t < expected_bands; ++t) {
          const int b = static_cast<int>(static_cast<long long>(n) * t / expected_bands);
          const int e = static_cast<int>(static_cast<long long>(n) * (t + 1) / expected_bands);
          EXPECT_EQ(got[static_cast<std::size_t>(t)], std::make_pair(b, e)) << "n=" << n << " threads=" << threads;
        }
      }
    }
  }
}

// forChunks: the chunks are the consecutive ranges [n k / K, n (k + 1) / K), each run once,
// K = chunks clamped to [threads, min(n, kMaxChunks)], and no more threads take part than asked.
TEST(Parallel, ChunksCoverTheRangeExactlyOnce) {
  for (int n : {0, 1, 2, 3, 9, 100, 480}) {
    for (int threads : {1, 2, 3, kMaxThreads}) {
      for (int chunks : {1, 2, 5, 16, kMaxChunks + 10}) {
        std::vector<std::atomic<int>> hits(static_cast<std::size_t>(n));
        std::mutex m;
        std::vector<std::pair<int, int>> got;
        std::set<std::thread::id> ids;
        forChunks(n, threads, chunks, [&](int begin, int end) {
          {
            std::lock_guard<std::mutex> lock(m);
            got.emplace_back(begin, end);
            ids.insert(std::this_thread::get_id());
          }
          for (int i = begin; i < end; ++i) ++hits[static_cast<std::size_t>(i)];
        });
        for (int i = 0; i < n; ++i) ASSERT_EQ(hits[static_cast<std::size_t>(i)].load(), 1) << "n=" << n << " i=" << i;
        const int t = std::clamp(threads, 1, std::min(kMaxThreads, std::max(1, n)));
        const int k = t == 1 ? 1 : std::clamp(chunks, t, std::max(t, std::min(kMaxChunks, n)));
        ASSERT_EQ(static_cast<int>(got.size()), k) << "n=" << n << " threads=" << threads << " chunks=" << chunks;
        EXPECT_LE(static_cast<int>(ids.size()), t);
        std::sort(got.begin(), got.end());
        for (int c = 0; c < k; ++c)
          EXPECT_EQ(got[static_cast<std::size_t>(c)],
                    std::make_pair(static_cast<int>(static_cast<long long>(n) * c / k),
                                   static_cast<int>(static_cast<long long>(n) * (c + 1) / k)));
      }
    }
  }
}

TEST(Parallel, FirstBandRunsOnTheCallingThread) {
  for (int threads = 1; threads <= kMaxThreads; ++threads) {
    std::thread::id first;
    forBands(480, threads, [&](int begin, int) {
      if (begin == 0) first = std::this_thread::get_id();
    });
    EXPECT_EQ(first, std::this_thread::get_id()) << "threads=" << threads;
  }
}

TEST(Parallel, ConcurrentCallersWithNestedWork) {
  constexpr int kCallers = 4, kCalls = 200;
  std::vector<std::thread> callers;
  std::atomic<int> failures{0};
  for (int c = 0; c < kCallers; ++c) {
    callers.emplace_back([c, &failures] {
      std::mt19937 rng(1234 + c);
      for (int call = 0; call < kCalls; ++call) {
        const int n = 1 + static_cast<int>(rng() % 300);
        const int threads = 1 + static_cast<int>(rng() % kMaxThreads);
        const int inner_threads = 1 + static_cast<int>(rng() % 4);
        // Each outer element i contributes the sum over [0, i % 50) computed by a nested call.
        std::atomic<uint64_t> total{0};
        forBands(n, threads, [&](int begin, int end) {
          for (int i = begin; i < end; ++i) total += bandSum(i % 50, inner_threads);
        });
        uint64_t expected = 0;
        for (int i = 0; i < n; ++i) expected += expectedSum(i % 50);
        if (total.load() != expected) ++failures;
        if (bandSum(n, threads) != expectedSum(n)) ++failures;
      }
    });
  }
  for (std::thread& t : callers) t.join();
  EXPECT_EQ(failures.load(), 0);
}

TEST(Parallel, NestedCallsDoNotDeadlock) {
  // Three levels, every level asking for every thread: the helpers run out, and each call then
  // runs its remaining bands itself.
  std::atomic<uint64_t> total{0};
  forBands(kMaxThreads, kMaxThreads, [&](int b0, int e0) {
    for (int i = b0; i < e0; ++i)
      forBands(kMaxThreads, kMaxThreads, [&](int b1, int e1) {
        for (int j = b1; j < e1; ++j) total += bandSum(100, kMaxThreads);
      });
  });
  EXPECT_EQ(total.load(), static_cast<uint64_t>(kMaxThreads) * kMaxThreads * expectedSum(100));
}

TEST(Parallel, ExceptionReachesTheCallerAndThePoolStaysUsable) {
  for (int threads = 2; threads <= kMaxThreads; ++threads) {
    for (int thrower = 0; thrower < threads; ++thrower) {
      const int n = 64;
      const int throw_begin = static_cast<int>(static_cast<long long>(n) * thrower / threads);
      EXPECT_THROW(forBands(n, threads,
                            [&](int begin, int) {
                              if (begin == throw_begin) throw std::runtime_error("band");
                            }),
                   std::runtime_error);
      EXPECT_EQ(bandSum(480, threads), expectedSum(480));
    }
  }
}

TEST(Parallel, KirschDoesNotDependOnThreads) {
  std::mt19937 rng(7);
  const int w = 161, h = 97;
  Image<uint8_t> gray(w, h);
  for (int i = 0; i < w * h; ++i) gray.data()[i] = static_cast<uint8_t>(rng());
  std::array<Image<uint16_t>, kNumDirections> reference;
  for (int threads : {1, 2, 3, 8}) {
    std::array<Image<uint16_t>, kNumDirections> out;
    std::array<ImageView<uint16_t>, kNumDirections> views;
    for (int d = 0; d < kNumDirections; ++d) {
      out[d].resize(w, h);
      views[d] = out[d].view();
    }
    ASSERT_TRUE(computeKirsch(gray.view(), views, threads).ok());
    if (threads == 1) {
      reference = out;
      continue;
    }
    for (int d = 0; d < kNumDirections; ++d)
      ASSERT_TRUE(std::equal(out[d].data(), out[d].data() + w * h, reference[d].data()))
          << "direction " << d << ", threads " << threads;
  }
}

namespace {

template <typename T>
bool samePixels(const Image<T>& a, const Image<T>& b) {
  return a.width() == b.width() && a.height() == b.height() &&
         std::equal(a.data(), a.data() + static_cast<std::size_t>(a.width()) * a.height(), b.data());
}

void expectSameFrame(const FrontEndFrame& a, const FrontEndFrame& b, const std::string& what) {
  EXPECT_TRUE(samePixels(a.smoothed_q13, b.smoothed_q13)) << what;
  EXPECT_TRUE(samePixels(a.magnitude_q13, b.magnitude_q13)) << what;
  EXPECT_TRUE(samePixels(a.theta_q13, b.theta_q13)) << what;
  for (int d = 0; d < kNumDirections; ++d) {
    EXPECT_TRUE(samePixels(a.kirsch[d], b.kirsch[d])) << what << " kirsch " << d;
    EXPECT_TRUE(samePixels(a.binary[d], b.binary[d])) << what << " binary " << d;
    EXPECT_TRUE(a.segments[d].segments == b.segments[d].segments) << what << " segments " << d;
    EXPECT_TRUE(a.segments[d].features == b.segments[d].features) << what << " features " << d;
    EXPECT_EQ(a.segments[d].dropped_pixels, b.segments[d].dropped_pixels) << what;
    EXPECT_EQ(a.segments[d].segment_overflow, b.segments[d].segment_overflow) << what;
  }
}

}  // namespace

TEST(Parallel, FrontEndDoesNotDependOnThreads) {
  sim::RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(sim::defaultDemoScene(), &scene).ok());
  const cv::Mat& demo = scene.image;
  ASSERT_EQ(demo.type(), CV_8UC1);
  std::mt19937 rng(11);
  Image<uint8_t> noise(203, 131);
  for (int i = 0; i < noise.width() * noise.height(); ++i) noise.data()[i] = static_cast<uint8_t>(rng());
  const std::vector<std::pair<std::string, ImageView<const uint8_t>>> inputs = {
      {"demo scene", ImageView<const uint8_t>(demo.data, demo.cols, demo.rows, demo.step)},
      {"noise", noise.view()}};
  for (const auto& input : inputs) {
    FrontEndFrame reference;
    for (int threads : {1, 2, 3, 8}) {
      FrontEndOptions options;
      options.threads = threads;
      FrontEnd fe(options);
      FrontEndFrame frame;
      ASSERT_TRUE(fe.process(input.second, PixelFormat::kMono8, &frame).ok());
      if (threads == 1) {
        reference = frame;
        continue;
      }
      expectSameFrame(frame, reference, input.first + ", threads " + std::to_string(threads));
    }
  }
}

TEST(Parallel, ConcurrentFrontEndsMatchTheSerialResult) {
  sim::RenderedScene scene;
  ASSERT_TRUE(sim::renderScene(sim::defaultDemoScene(), &scene).ok());
  const ImageView<const uint8_t> in(scene.image.data, scene.image.cols, scene.image.rows, scene.image.step);
  FrontEndFrame reference;
  ASSERT_TRUE(FrontEnd().process(in, PixelFormat::kMono8, &reference).ok());
  std::vector<FrontEndFrame> frames(3);
  std::vector<std::thread> runners;
  for (int r = 0; r < 3; ++r)
    runners.emplace_back([&, r] {
      FrontEndOptions options;
      options.threads = 2 + r;
      FrontEnd fe(options);
      for (int i = 0; i < 10; ++i) fe.process(in, PixelFormat::kMono8, &frames[static_cast<std::size_t>(r)]);
    });
  for (std::thread& t : runners) t.join();
  for (int r = 0; r < 3; ++r) expectSameFrame(frames[static_cast<std::size_t>(r)], reference, "runner " + std::to_string(r));
}
