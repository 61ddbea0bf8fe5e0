// A temporary directory for a test, removed with everything in it when the object goes.
#pragma once

#include <cstdlib>
#include <string>
#include <vector>

#include <stdlib.h>

namespace ravven_tag {
namespace testing_support {

class TempDir {
 public:
  // $TMPDIR (else /tmp)/<prefix>XXXXXX; path() is empty when it cannot be made.
  explicit TempDir(const std::string& prefix = "ravven_test_") {
    const char* t = std::getenv("TMPDIR");
    std::string tmpl = std::string(t != nullptr ? t : "/tmp") + "/" + prefix + "XXXXXX";
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    path_ = ::mkdtemp(buf.data()) != nullptr ? std::string(buf.data()) : std::string();
  }
  ~TempDir() {
    if (!path_.empty()) {
      const std::string cmd = "rm -rf '" + path_ + "'";
      const int ignored = std::system(cmd.c_str());
      (void)ignored;
    }
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace testing_support
}  // namespace ravven_tag
