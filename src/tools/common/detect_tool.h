// The `detect` tool: the single-image detector users know from AprilTag's demo and
// apriltag_ros's single-image service.
//
//   detect [--family F]... [--backend ravven|apriltag3] [--camera fx,fy,cx,cy[,k1,k2,p1,p2,k3]]
//          [--tag-size M] [--max-hamming N] [--repeat N] [--json] [--annotate DIR] IMAGE...
//
// Plain output, one line per detection:
//   FILE ID HAMMING MARGIN x0 y0 x1 y1 x2 y2 x3 y3 [tx ty tz qx qy qz qw]
// corners in AprilTag 3's order and pixel convention (the centre of pixel (i, j) at
// (i + 0.5, j + 0.5)); the pose (tag in the camera frame, metres, quaternion x y z w) with
// --camera and --tag-size. Last line: "# frames N detections M mean_ms T". --json: one JSON
// object per detection and a final summary object. --annotate DIR: a picture per image,
// DIR/<stem>_detections.png. A bad file: one line
// "detect: FILE: reason" on stderr, the run goes on; exit 1 if any file failed, 2 on a usage error.
#pragma once

#include <ostream>

namespace ravven_tag {
namespace tools {

int runDetectTool(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace tools
}  // namespace ravven_tag
