// Lazy debug images of the front-end stages (debug_images.h).
#include "common/debug_images.h"

#include <sensor_msgs/image_encodings.h>

#include <map>
#include <opencv2/core.hpp>

#include "common/stage_pictures.h"

namespace ravven_tag {

const char* debugTopic(DebugPicture p) {
  static const char* const kTopics[kNumDebugPictures] = {
      "preprocess/debug", "gradient/debug", "kirsch/debug", "binarize/debug", "segmenter/debug"};
  return kTopics[static_cast<int>(p)];
}

void resetFrame(int w, int h, FrontEndFrame* f) {
  f->gray.resize(w, h, 0);
  f->smoothed_q13.resize(w, h, 0);
  f->magnitude_q13.resize(w, h, 0);
  f->theta_q13.resize(w, h, 0);
  for (int d = 0; d < kNumDirections; ++d) {
    f->kirsch[d].resize(w, h, 0);
    f->binary[d].resize(w, h, 0);
    f->segments[d].clear();
  }
  f->statistics = FrameStatistics();
  f->thresholds_from = FrameStatistics();
  f->timings.clear();
}

void DebugOutputs::init(StageNodelet* owner, const std::vector<DebugPicture>& pictures) {
  owner_ = owner;
  for (DebugPicture p : pictures)
    outputs_.emplace_back(p, owner->advertiseLazy<sensor_msgs::Image>(debugTopic(p), 2));
}

bool DebugOutputs::anyWanted() const {
  for (const auto& o : outputs_)
    if (StageNodelet::wanted(o.second)) return true;
  return false;
}

namespace {

// The stage picture names (stagePictureNames()) that make up each debug picture.
std::vector<std::string> partsOf(DebugPicture p) {
  switch (p) {
    case DebugPicture::kPreprocess:
      return {"smoothed"};
    case DebugPicture::kGradient:
      return {"theta"};
    case DebugPicture::kKirsch:
      return {"kirsch_N", "kirsch_NW", "kirsch_W", "kirsch_SW"};
    case DebugPicture::kBinarize:
      return {"binary_N", "binary_NW", "binary_W", "binary_SW"};
    case DebugPicture::kSegmenter:
      return {"segments_all"};
  }
  return {};
}

// One picture, or four as a 2x2 mosaic at full resolution, written straight into the message.
sensor_msgs::Image::Ptr compose(const std::vector<const cv::Mat*>& parts,
                                const std_msgs::Header& header) {
  if (parts.empty()) return nullptr;
  const int w = parts[0]->cols, h = parts[0]->rows;
  const int cols = parts.size() == 1 ? 1 : 2;
  const int rows = static_cast<int>((parts.size() + cols - 1) / cols);
  sensor_msgs::Image::Ptr msg = boost::make_shared<sensor_msgs::Image>();
  msg->header = header;
  msg->width = static_cast<uint32_t>(w * cols);
  msg->height = static_cast<uint32_t>(h * rows);
  msg->encoding = sensor_msgs::image_encodings::BGR8;
  msg->step = msg->width * 3;
  msg->data.assign(static_cast<std::size_t>(msg->step) * msg->height, 0);
  cv::Mat canvas(static_cast<int>(msg->height), static_cast<int>(msg->width), CV_8UC3,
                 msg->data.data(), msg->step);
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const int c = static_cast<int>(i) % cols, r = static_cast<int>(i) / cols;
    parts[i]->copyTo(canvas(cv::Rect(c * w, r * h, w, h)));
  }
  return msg;
}

}  // namespace

void DebugOutputs::publish(const FrontEndFrame& frame, const std_msgs::Header& header) {
  if (!anyWanted()) return;
  const std::vector<tools::StagePicture> pictures = tools::makeStagePictures(frame);
  std::map<std::string, const cv::Mat*> by_name;
  for (const auto& p : pictures) by_name[p.name] = &p.bgr;
  for (const auto& o : outputs_) {
    if (!StageNodelet::wanted(o.second)) continue;
    std::vector<const cv::Mat*> parts;
    for (const std::string& name : partsOf(o.first)) {
      const auto it = by_name.find(name);
      if (it != by_name.end()) parts.push_back(it->second);
    }
    sensor_msgs::Image::Ptr msg = compose(parts, header);
    if (msg) owner_->publishShared(o.second, msg);
  }
}

}  // namespace ravven_tag
