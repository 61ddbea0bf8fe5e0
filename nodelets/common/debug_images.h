// Lazy debug images of the front-end stages (thesis Figs. 5.28-5.52), drawn by the `stages`
// tool's renderer (src/tools/common/stage_pictures.h) from a FrontEndFrame:
//   preprocess/debug  the smoothed image
//   gradient/debug    hue = theta, value = magnitude
//   kirsch/debug      the four Kirsch responses, 2x2 (N NW / W SW)
//   binarize/debug    the four binary planes over the gray image, 2x2
//   segmenter/debug   the segments of all directions (colour = direction)
// Only computed when subscribed. A chain nodelet holds only some planes of a frame: it fills what
// it has (copyPlane) and the renderer draws the rest as zero (e.g. the segments over black).
#pragma once

#include <sensor_msgs/Image.h>

#include <array>
#include <string>
#include <vector>

#include "common/stage_nodelet.h"
#include "ravven_tag/front_end.h"

namespace ravven_tag {

enum class DebugPicture { kPreprocess = 0, kGradient, kKirsch, kBinarize, kSegmenter };
constexpr int kNumDebugPictures = 5;
const char* debugTopic(DebugPicture p);  // "preprocess/debug", ...

// Sizes every plane of `frame` to width x height, zero-filled (before copying the planes one has).
void resetFrame(int width, int height, FrontEndFrame* frame);
template <typename T>
void copyPlane(ImageView<const T> src, Image<T>* dst) {
  dst->resize(src.width, src.height);
  for (int y = 0; y < src.height; ++y)
    std::copy(src.row(y), src.row(y) + src.width, dst->data() + y * src.width);
}

// The debug outputs of one nodelet (a subset of the five).
class DebugOutputs {
 public:
  void init(StageNodelet* owner, const std::vector<DebugPicture>& pictures);
  bool anyWanted() const;
  // Draws and publishes every subscribed picture of `frame` (one renderer call for all).
  void publish(const FrontEndFrame& frame, const std_msgs::Header& header);

 private:
  StageNodelet* owner_ = nullptr;
  std::vector<std::pair<DebugPicture, ros::Publisher>> outputs_;
};

}  // namespace ravven_tag
