// Tests of the FrameSource implementations (frame_source.h; docs/design.md "FPGA backend") without
// hardware: the emulated device's file stands in for /dev/mem (its offsets are the "physical"
// addresses), for a UIO device (with a fake sysfs tree; its layout is map0 + map1 at page
// offsets) and for itself (FileFrameSource). The interrupt side of UIO is one end of a socketpair.
#include "ravven_tag/fpga/frame_source.h"

#include <fcntl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "ravven_tag/fpga/emulated_device.h"
#include "ravven_tag/fpga/fpga_decoder.h"
#include "support/temp_dir.h"

namespace ravven_tag {
namespace fpga {
namespace {

constexpr int kW = 64;
constexpr int kH = 48;

using testing_support::TempDir;  // removed with its files at the end of the test

void writeText(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

void makeDirs(const std::string& path) {
  const std::string cmd = "mkdir -p '" + path + "'";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
}

// A fake /sys/class/uio/<name>/maps tree for an emulated device file.
void makeFakeSysfs(const std::string& root, const std::string& name, uint64_t ring_bytes,
                   bool with_offset = true) {
  for (int m = 0; m < 2; ++m) {
    const std::string dir = root + "/" + name + "/maps/map" + std::to_string(m);
    makeDirs(dir);
    writeText(dir + "/addr", m == 0 ? "0x43c00000\n" : "0x1f000000\n");
    char size[32];
    std::snprintf(size, sizeof(size), "0x%llx\n",
                  static_cast<unsigned long long>(m == 0 ? kRegisterPageBytes : ring_bytes));
    writeText(dir + "/size", size);
    if (with_offset) writeText(dir + "/offset", "0x0\n");
    writeText(dir + "/name", m == 0 ? "regs\n" : "ring\n");
  }
}

Image<uint8_t> testImage(int seed) {
  Image<uint8_t> img(kW, kH);
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      // A bright square on a ramp: some edges for the segmenter.
      const bool inside = x > 16 + seed && x < 40 + seed && y > 10 && y < 34;
      img.at(x, y) = static_cast<uint8_t>(inside ? 220 : 30 + x);
    }
  }
  return img;
}

uint64_t fileSize(const std::string& path) {
  struct stat sb;
  return ::stat(path.c_str(), &sb) == 0 ? static_cast<uint64_t>(sb.st_size) : 0;
}

TEST(CheckWindowAccess, RefusesEverythingOutside) {
  EXPECT_TRUE(checkWindowAccess(4096, 0, 4).ok());
  EXPECT_TRUE(checkWindowAccess(4096, 4092, 4).ok());
  EXPECT_TRUE(checkWindowAccess(4096, 0, 4096).ok());
  EXPECT_TRUE(checkWindowAccess(4096, 4096, 0).ok());
  EXPECT_EQ(checkWindowAccess(4096, 4093, 4).code, StatusCode::kOutOfRange);
  EXPECT_EQ(checkWindowAccess(4096, 4096, 1).code, StatusCode::kOutOfRange);
  EXPECT_EQ(checkWindowAccess(4096, 0, 4097).code, StatusCode::kOutOfRange);
  EXPECT_EQ(checkWindowAccess(4096, 1ull << 40, 4).code, StatusCode::kOutOfRange);
  // offset + length would wrap around 2^64 and look small.
  EXPECT_EQ(checkWindowAccess(4096, 8, UINT64_MAX - 3).code, StatusCode::kOutOfRange);
  EXPECT_EQ(checkWindowAccess(UINT64_MAX, UINT64_MAX, 1).code, StatusCode::kOutOfRange);
  EXPECT_EQ(checkWindowAccess(0, 0, 1).code, StatusCode::kOutOfRange);
}

TEST(UioSysfs, ParsesMapsHexDecimalAndMissingOffset) {
  TempDir tmp;
  ASSERT_FALSE(tmp.path().empty());
  const std::string root = tmp.path() + "/sys";
  makeFakeSysfs(root, "uio4", 0x30000);
  UioMap m;
  ASSERT_TRUE(readUioMap(root, "uio4", 0, &m).ok());
  EXPECT_EQ(m.addr, 0x43c00000u);
  EXPECT_EQ(m.size, kRegisterPageBytes);
  EXPECT_EQ(m.offset, 0u);
  ASSERT_TRUE(readUioMap(root, "uio4", 1, &m).ok());
  EXPECT_EQ(m.addr, 0x1f000000u);
  EXPECT_EQ(m.size, 0x30000u);

  writeText(root + "/uio4/maps/map1/offset", "256\n");  // decimal works too
  ASSERT_TRUE(readUioMap(root, "uio4", 1, &m).ok());
  EXPECT_EQ(m.offset, 256u);
  ASSERT_EQ(std::remove((root + "/uio4/maps/map1/offset").c_str()), 0);  // older kernels
  ASSERT_TRUE(readUioMap(root, "uio4", 1, &m).ok());
  EXPECT_EQ(m.offset, 0u);

  EXPECT_EQ(readUioMap(root, "uio4", 2, &m).code, StatusCode::kIoError);
  EXPECT_EQ(readUioMap(root, "uio9", 0, &m).code, StatusCode::kIoError);
  writeText(root + "/uio4/maps/map0/size", "lots\n");
  EXPECT_EQ(readUioMap(root, "uio4", 0, &m).code, StatusCode::kInvalidArgument);
  writeText(root + "/uio4/maps/map0/size", "0x0\n");
  EXPECT_EQ(readUioMap(root, "uio4", 0, &m).code, StatusCode::kInvalidArgument);
  writeText(root + "/uio4/maps/map0/size", "-4096\n");
  EXPECT_EQ(readUioMap(root, "uio4", 0, &m).code, StatusCode::kInvalidArgument);
}

TEST(UioFrameSource, MapsTheDeviceFromSysfsAndPollsWithoutInterrupt) {
  TempDir tmp;
  ASSERT_FALSE(tmp.path().empty());
  makeDirs(tmp.path() + "/dev");
  const std::string dev_path = tmp.path() + "/dev/uio3";
  std::unique_ptr<EmulatedDevice> dev;
  ASSERT_TRUE(EmulatedDevice::create(dev_path, kW, kH, 2, &dev).ok());
  const uint64_t ring_bytes = fileSize(dev_path) - emulatedRingOffset();
  makeFakeSysfs(tmp.path() + "/sys", "uio3", ring_bytes);

  FrameSourceConfig cfg;
  cfg.kind = FrameSourceKind::kUio;
  cfg.path = dev_path;
  cfg.sysfs_root = tmp.path() + "/sys";
  std::unique_ptr<FrameSource> src;
  ASSERT_TRUE(openFrameSource(cfg, &src).ok());
  auto* uio = dynamic_cast<UioFrameSource*>(src.get());
  ASSERT_NE(uio, nullptr);
  EXPECT_FALSE(uio->interruptsActive());  // a regular file: counter polling only
  EXPECT_EQ(src->registerWindowBytes(), kRegisterPageBytes);
  EXPECT_EQ(src->ringWindowBytes(), ring_bytes);

  FrameRef ref;
  EXPECT_EQ(src->waitFrame(std::chrono::milliseconds(5), &ref).code, StatusCode::kTimeout);
  const Image<uint8_t> img = testImage(0);
  ASSERT_TRUE(dev->writeFrame(img.cview()).ok());
  ASSERT_TRUE(src->waitFrame(std::chrono::milliseconds(100), &ref).ok());
  EXPECT_EQ(ref.frame_counter, 1u);
  EXPECT_EQ(ref.index, 0);
  EXPECT_EQ(ref.width, kW);
  EXPECT_EQ(ref.height, kH);
  FpgaFrameDecoder decoder(src.get());
  FpgaFrame frame;
  ASSERT_TRUE(decoder.decodeFrame(ref, &frame).ok());
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) ASSERT_EQ(frame.decoded.gray.at(x, y), img.at(x, y));
  }

  // A sysfs map smaller than the register map needs is refused.
  writeText(tmp.path() + "/sys/uio3/maps/map0/size", "0x100\n");
  UioFrameSource small;
  EXPECT_EQ(small.open(cfg).code, StatusCode::kOutOfRange);
  EXPECT_FALSE(small.isOpen());
  // No sysfs entry: an I/O error, not a crash.
  cfg.path = tmp.path() + "/dev/uio8";
  EXPECT_EQ(small.open(cfg).code, StatusCode::kIoError);
}

TEST(UioFrameSource, WakesOnTheInterruptAndReenablesIt) {
  TempDir tmp;
  ASSERT_FALSE(tmp.path().empty());
  makeDirs(tmp.path() + "/dev");
  const std::string dev_path = tmp.path() + "/dev/uio0";
  std::unique_ptr<EmulatedDevice> dev;
  ASSERT_TRUE(EmulatedDevice::create(dev_path, kW, kH, 3, &dev).ok());
  makeFakeSysfs(tmp.path() + "/sys", "uio0", fileSize(dev_path) - emulatedRingOffset());
  int sv[2];
  ASSERT_EQ(::socketpair(AF_UNIX, SOCK_STREAM, 0, sv), 0);
  ASSERT_EQ(::fcntl(sv[1], F_SETFL, O_NONBLOCK), 0);
  dev->setInterruptFd(sv[1]);

  FrameSourceConfig cfg;
  cfg.kind = FrameSourceKind::kUio;
  cfg.path = dev_path;
  cfg.sysfs_root = tmp.path() + "/sys";
  cfg.interrupt_fd = sv[0];
  // A polling period far beyond the wait: only the interrupt can end the wait early.
  cfg.poll_interval_ms = 60000;
  UioFrameSource src;
  ASSERT_TRUE(src.open(cfg).ok());
  EXPECT_TRUE(src.interruptsActive());
  EXPECT_NE(dev->readRegister(kRegControl) & kControlIrqEnable, 0u) << "open enables the interrupt";

  const Image<uint8_t> img = testImage(1);
  std::thread writer([&dev, &img]() {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    dev->writeFrame(img.cview());
  });
  FrameRef ref;
  const Status st = src.waitFrame(std::chrono::milliseconds(20000), &ref);
  writer.join();
  ASSERT_TRUE(st.ok()) << st.toString();
  EXPECT_EQ(ref.frame_counter, 1u);
  EXPECT_EQ(src.interruptCount(), 1u);

  // The re-enable writes (one at open, one per interrupt) arrive at the device side as 4-byte 1s.
  int32_t words[4] = {0, 0, 0, 0};
  const ssize_t got = ::read(sv[1], words, sizeof(words));
  ASSERT_EQ(got, static_cast<ssize_t>(2 * sizeof(int32_t)));
  EXPECT_EQ(words[0], 1);
  EXPECT_EQ(words[1], 1);

  // The interrupt side closing does not stop the source: it falls back to counter polling.
  ::close(sv[1]);
  dev->setInterruptFd(-1);
  src.close();
  cfg.poll_interval_ms = 2;
  ASSERT_TRUE(src.open(cfg).ok());  // the re-enable write fails: polling from the start
  ASSERT_TRUE(dev->writeFrame(img.cview()).ok());
  EXPECT_TRUE(src.waitFrame(std::chrono::milliseconds(500), &ref).ok());
  EXPECT_EQ(ref.frame_counter, 2u);
  EXPECT_FALSE(src.interruptsActive());
  ::close(sv[0]);
}

class DevMemTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(tmp_.path().empty());
    path_ = tmp_.path() + "/mem";
    ASSERT_TRUE(EmulatedDevice::create(path_, kW, kH, 2, &dev_).ok());
    cfg_.kind = FrameSourceKind::kDevMem;
    cfg_.path = path_;  // offsets of this file are the "physical addresses"
    cfg_.registers = {0, kRegisterPageBytes};
    cfg_.buffers = {emulatedRingOffset(), fileSize(path_) - emulatedRingOffset()};
  }
  TempDir tmp_;
  std::string path_;
  std::unique_ptr<EmulatedDevice> dev_;
  FrameSourceConfig cfg_;
};

TEST_F(DevMemTest, ReadsFramesInsideTheWindows) {
  DevMemFrameSource src;
  ASSERT_TRUE(src.open(cfg_).ok());
  ASSERT_TRUE(dev_->writeFrame(testImage(2).cview()).ok());
  FrameRef ref;
  ASSERT_TRUE(src.waitFrame(std::chrono::milliseconds(100), &ref).ok());
  FpgaFrameDecoder decoder(&src);
  FpgaFrame frame;
  EXPECT_TRUE(decoder.decodeFrame(ref, &frame).ok());
  uint32_t v = 0;
  ASSERT_TRUE(src.readRegister(kRegId, &v).ok());
  EXPECT_EQ(v, kDeviceId);
}

TEST_F(DevMemTest, RefusesEveryRegisterAccessOutsideTheWindow) {
  DevMemFrameSource src;
  ASSERT_TRUE(src.open(cfg_).ok());
  uint32_t v = 0;
  EXPECT_TRUE(src.readRegister(kRegisterPageBytes - 4, &v).ok());
  for (uint32_t off : {static_cast<uint32_t>(kRegisterPageBytes), 0x2000u, 0xFFFFFFFCu}) {
    EXPECT_EQ(src.readRegister(off, &v).code, StatusCode::kOutOfRange) << off;
    EXPECT_EQ(src.writeRegister(off, 1).code, StatusCode::kOutOfRange) << off;
  }
  EXPECT_EQ(src.readRegister(kRegKHiQ8 + 1, &v).code, StatusCode::kOutOfRange);  // misaligned
  // Status registers and the buffer table are the device's: not writable.
  EXPECT_EQ(src.writeRegister(kRegFrameCounter, 7).code, StatusCode::kOutOfRange);
  EXPECT_EQ(src.writeRegister(regBufferFrame(0), 7).code, StatusCode::kOutOfRange);
  EXPECT_EQ(dev_->readRegister(kRegFrameCounter), 0u);
  EXPECT_TRUE(src.writeRegister(kRegKHiQ8, 2000).ok());
  EXPECT_EQ(dev_->readRegister(kRegKHiQ8), 2000u);
}

TEST_F(DevMemTest, RefusesALayoutOutsideTheRingWindow) {
  // The configured ring window is one buffer short of what the device says it has.
  const uint64_t buffer_bytes = dev_->readRegister(kRegBufferBytes);
  cfg_.buffers.size -= buffer_bytes;
  DevMemFrameSource src;
  ASSERT_TRUE(src.open(cfg_).ok());
  ASSERT_TRUE(dev_->writeFrame(testImage(0).cview()).ok());
  FrameRef ref;
  EXPECT_EQ(src.waitFrame(std::chrono::milliseconds(100), &ref).code, StatusCode::kOutOfRange);
  EXPECT_EQ(ref.words, nullptr);

  // A device (or a stray write) claiming huge buffers in the full window: refused as well.
  cfg_.buffers.size += buffer_bytes;
  ASSERT_TRUE(src.open(cfg_).ok());
  dev_->writeRegister(kRegBufferBytes, 0x40000000u);
  EXPECT_EQ(src.waitFrame(std::chrono::milliseconds(100), &ref).code, StatusCode::kOutOfRange);
  dev_->writeRegister(kRegBufferBytes, static_cast<uint32_t>(buffer_bytes));
  dev_->writeRegister(kRegWidth, 0);  // nonsense layout
  ASSERT_TRUE(dev_->writeFrame(testImage(0).cview()).ok());  // the device itself ignores WIDTH
  EXPECT_EQ(src.waitFrame(std::chrono::milliseconds(100), &ref).code, StatusCode::kCorruptStream);
}

TEST_F(DevMemTest, RefusesBadWindows) {
  DevMemFrameSource src;
  FrameSourceConfig c = cfg_;
  c.registers.size = 0;
  EXPECT_EQ(src.open(c).code, StatusCode::kInvalidArgument);
  c = cfg_;
  c.registers.size = 0x100;  // below the register map
  EXPECT_EQ(src.open(c).code, StatusCode::kOutOfRange);
  c = cfg_;
  c.buffers.base = 0x800;  // overlaps the register window
  EXPECT_EQ(src.open(c).code, StatusCode::kInvalidArgument);
  c = cfg_;
  c.buffers.base = UINT64_MAX - 10;
  EXPECT_EQ(src.open(c).code, StatusCode::kOutOfRange);
  c = cfg_;
  c.registers.base = emulatedRingOffset();  // no device there: the ID check refuses it
  c.buffers.base = 0x100000;
  EXPECT_NE(src.open(c).code, StatusCode::kOk);
  EXPECT_FALSE(src.isOpen());
}

TEST(FileFrameSource, RefusesFilesThatAreNoDevice) {
  TempDir tmp;
  FileFrameSource src;
  FrameSourceConfig cfg;
  cfg.path = tmp.path() + "/absent";
  EXPECT_EQ(src.open(cfg).code, StatusCode::kIoError);
  cfg.path = tmp.path() + "/tiny";
  writeText(cfg.path, "RVTG");
  EXPECT_EQ(src.open(cfg).code, StatusCode::kOutOfRange);
  cfg.path = tmp.path() + "/zeros";
  { std::ofstream(cfg.path) << std::string(3 * emulatedRingOffset(), '\0'); }
  EXPECT_EQ(src.open(cfg).code, StatusCode::kInvalidArgument);
  EXPECT_FALSE(src.isOpen());
  FrameRef ref;
  EXPECT_EQ(src.waitFrame(std::chrono::milliseconds(1), &ref).code, StatusCode::kInvalidArgument);
  uint32_t v;
  EXPECT_EQ(src.readRegister(0, &v).code, StatusCode::kInvalidArgument);
}

TEST(FileFrameSource, CountsSkippedFramesAndDetectsReuseOfABuffer) {
  TempDir tmp;
  const std::string path = tmp.path() + "/emu";
  std::unique_ptr<EmulatedDevice> dev;
  ASSERT_TRUE(EmulatedDevice::create(path, kW, kH, 2, &dev).ok());
  FrameSourceConfig cfg;
  cfg.path = path;
  FileFrameSource src;
  ASSERT_TRUE(src.open(cfg).ok());
  const Image<uint8_t> img = testImage(0);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(dev->writeFrame(img.cview()).ok());
  FrameRef ref;
  ASSERT_TRUE(src.waitFrame(std::chrono::milliseconds(100), &ref).ok());
  EXPECT_EQ(ref.frame_counter, 3u);  // the newest, even though published before open
  EXPECT_EQ(ref.frames_skipped, 0u);
  EXPECT_EQ(ref.index, 0);
  EXPECT_TRUE(src.isCurrent(ref));
  // No new frame: the same one is not returned twice.
  FrameRef again;
  EXPECT_EQ(src.waitFrame(std::chrono::milliseconds(5), &again).code, StatusCode::kTimeout);

  ASSERT_TRUE(dev->writeFrame(img.cview()).ok());  // buffer 1
  EXPECT_TRUE(src.isCurrent(ref));
  ASSERT_TRUE(dev->writeFrame(img.cview()).ok());  // buffer 0 again: ref is gone
  EXPECT_FALSE(src.isCurrent(ref));
  FpgaFrameDecoder decoder(&src);
  FpgaFrame frame;
  const Status st = decoder.decodeFrame(ref, &frame);
  EXPECT_EQ(st.code, StatusCode::kCorruptStream);
  EXPECT_EQ(decoder.counters().overwritten_frames, 1u);

  ASSERT_TRUE(src.waitFrame(std::chrono::milliseconds(100), &ref).ok());
  EXPECT_EQ(ref.frame_counter, 5u);
  EXPECT_EQ(ref.frames_skipped, 1u);  // frame 4 was never returned
}

TEST(FileFrameSource, ReconfigurationRoundTripsThroughTheRegisters) {
  TempDir tmp;
  const std::string path = tmp.path() + "/emu";
  std::unique_ptr<EmulatedDevice> dev;
  ASSERT_TRUE(EmulatedDevice::create(path, kW, kH, 2, &dev).ok());
  FrameSourceConfig cfg;
  cfg.path = path;
  FileFrameSource src;
  ASSERT_TRUE(src.open(cfg).ok());
  FrontEndOptions o;
  ASSERT_TRUE(readFrontEndOptions(src, &o).ok());
  EXPECT_EQ(o.binarize.statistics_mode, StatisticsMode::kPreviousFrame);
  o.binarize.k_hi_q8 = 2500;
  o.binarize.orientation_gate_q13 = 0;
  o.preprocess.gray_mode = GrayMode::kBt601;
  uint32_t commit = 0;
  ASSERT_TRUE(writeFrontEndOptions(&src, o, &commit).ok());
  FrontEndOptions back;
  ASSERT_TRUE(readFrontEndOptions(src, &back).ok());
  EXPECT_EQ(back.binarize.k_hi_q8, 2500);
  EXPECT_EQ(back.binarize.orientation_gate_q13, 0);
  EXPECT_EQ(back.preprocess.gray_mode, GrayMode::kBt601);
  uint32_t applied = 0;
  ASSERT_TRUE(src.readRegister(kRegConfigApplied, &applied).ok());
  EXPECT_NE(applied, commit);  // latched at the next frame only
  ASSERT_TRUE(dev->writeFrame(testImage(0).cview()).ok());
  ASSERT_TRUE(src.readRegister(kRegConfigApplied, &applied).ok());
  EXPECT_EQ(applied, commit);
  EXPECT_EQ(dev->activeOptions().binarize.k_hi_q8, 2500);

  // Capacities are the device's, not writable.
  FrontEndOptions wrong = o;
  wrong.segmenter.segment_capacity = 100;
  EXPECT_EQ(writeFrontEndOptions(&src, wrong).code, StatusCode::kInvalidArgument);
}

TEST(FileFrameSource, RefusesOptionsTheDeviceCannotRun) {
  TempDir tmp;
  const std::string path = tmp.path() + "/emu";
  EmulatedDeviceOptions lean;
  lean.capabilities = 0;  // the hardware's previous-frame statistics and shift-add gray only
  std::unique_ptr<EmulatedDevice> dev;
  ASSERT_TRUE(EmulatedDevice::create(path, kW, kH, 2, &dev, lean).ok());
  FrameSourceConfig cfg;
  cfg.path = path;
  FileFrameSource src;
  ASSERT_TRUE(src.open(cfg).ok());
  FrontEndOptions o = deviceResetOptions();
  EXPECT_TRUE(writeFrontEndOptions(&src, o).ok());
  o.binarize.statistics_mode = StatisticsMode::kCurrentFrame;
  EXPECT_EQ(writeFrontEndOptions(&src, o).code, StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fpga
}  // namespace ravven_tag
