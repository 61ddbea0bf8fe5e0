// The `stages` tool: runs the front end (stages 1-5) on image files or on the built-in synthetic
// scene, writes one picture per stage output (stage_pictures.h) and prints a per-stage timing
// table like the thesis's Tables 5.19-5.22, the segment and overflow counts and the Kirsch
// statistics.
//
//   stages IMAGE... --out DIR [--demo] [--gray-mode shift-add|bt601] [--stats current|previous]
//          [--k-lo F] [--k-hi F] [--t-mag F] [--repeat N] [--quiet]
//
// Pictures go to DIR/<image stem>/<picture>.png. A bad input gets one line on `err`,
// "stages: <file>: <reason>", and the run goes on with the next image; the exit status is 0 when
// every image succeeded, 1 when any failed, 2 for a usage error.
#pragma once

#include <ostream>

namespace ravven_tag {
namespace tools {

// argv[0] is the program name. Never throws; OpenCV errors become error lines.
int runStagesTool(int argc, char** argv, std::ostream& out, std::ostream& err);

}  // namespace tools
}  // namespace ravven_tag
