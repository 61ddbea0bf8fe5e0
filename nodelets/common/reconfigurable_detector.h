// The detector option updates of the Detector and QuadDecodePose nodelets, defined once. The
// dynamic_reconfigure server's callback only stores the new config and counts it; on the next
// frame update() builds the DetectorOptions (the tag parameters, the config's stages, the stage's
// threads) and applies them with applyDetectorOptions (config_options.h): the front-end and quad
// options in place, decode and pose options through a new Detector. A failed change keeps the
// previous detector.
//   Config          the generated config class (DetectorConfig, QuadDecodePoseConfig)
//   kWithFrontEnd   whether the config carries stages 1-5 (the fused Detector) or not
#pragma once

#include <dynamic_reconfigure/server.h>
#include <ros/node_handle.h>

#include <boost/thread/recursive_mutex.hpp>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "common/config_options.h"
#include "common/detection_output.h"
#include "ravven_tag/detector.h"

namespace ravven_tag {

template <typename Config, bool kWithFrontEnd>
class ReconfigurableDetector {
 public:
  // Starts the reconfigure server on `pnh` (its first callback stores the initial config).
  // `tags` must outlive this object.
  void init(const ros::NodeHandle& pnh, const TagParams* tags) {
    tags_ = tags;
    server_.reset(new Server(mutex_, pnh));
    server_->setCallback([this](Config& c, uint32_t) {
      config_ = c;
      ++generation_;
    });
  }

  // Applies the configuration when it changed since the last call (or no detector exists yet);
  // `report(text)` is then called with "" on success or the error. Returns whether there is a
  // detector to use.
  template <typename Report>
  bool update(int threads, const Report& report) {
    Config config;
    uint64_t generation;
    {
      std::lock_guard<boost::recursive_mutex> lock(mutex_);
      config = config_;
      generation = generation_;
    }
    if (detector_ && generation == applied_generation_) return true;
    DetectorOptions o;
    o.families = tags_->families;
    o.default_tag_size_m = tags_->default_size_m;
    o.tag_sizes_m = tags_->sizes_m;
    if constexpr (kWithFrontEnd) {
      o.front_end.preprocess = preprocessFromConfig(config);
      o.front_end.kirsch = kirschFromConfig(config);
      o.front_end.binarize = binarizeFromConfig(config);
      o.front_end.segmenter = segmenterFromConfig(config);
      o.front_end.threads = threads;
    }
    o.quads = quadsFromConfig(config);
    o.quads.threads = threads;
    o.decode = decodeFromConfig(config);
    o.pose = poseFromConfig(config);
    const Status st = applyDetectorOptions(o, kWithFrontEnd, &detector_);
    applied_generation_ = generation;
    if (!st.ok()) {
      report("detector options: " + st.message);
      return detector_ != nullptr;
    }
    report(std::string());
    return true;
  }

  Detector* get() const { return detector_.get(); }
  Detector* operator->() const { return detector_.get(); }

 private:
  using Server = dynamic_reconfigure::Server<Config>;
  boost::recursive_mutex mutex_;
  Config config_ = Config::__getDefault__();
  uint64_t generation_ = 0, applied_generation_ = 0;
  std::unique_ptr<Server> server_;
  const TagParams* tags_ = nullptr;
  std::unique_ptr<Detector> detector_;
};

}  // namespace ravven_tag
