#include "ff/io/atomic_file.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "ff/core/error.h"

namespace ff {

namespace fs = std::filesystem;

namespace {

std::string TempPathFor(const std::string& path) {
  return path + ".tmp." + std::to_string(static_cast<long>(::getpid()));
}

void RemoveQuietly(const std::string& path) {
  std::error_code ec;
  fs::remove(path, ec);
}

}  // namespace

AtomicOutputPath::AtomicOutputPath(std::string final_path)
    : final_path_(std::move(final_path)), temp_path_(TempPathFor(final_path_)) {
  FF_CHECK(!final_path_.empty(), "output path is empty");
}

AtomicOutputPath::~AtomicOutputPath() {
  if (!committed_) RemoveQuietly(temp_path_);
}

void AtomicOutputPath::Commit() {
  FF_CHECK(!committed_, final_path_, ": already committed");
  if (std::rename(temp_path_.c_str(), final_path_.c_str()) != 0) {
    const int err = errno;
    RemoveQuietly(temp_path_);
    Fail(final_path_, ": cannot write (rename from temporary failed: ", std::strerror(err), ")");
  }
  committed_ = true;
}

void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& write) {
  AtomicOutputPath out(path);
  {
    std::ofstream stream(out.temp_path(), std::ios::binary | std::ios::trunc);
    if (!stream) {
      Fail(path, ": cannot create file (", std::strerror(errno), ")");
    }
    write(stream);  // an exception here destroys `out`, which removes the temporary
    stream.flush();
    if (!stream) Fail(path, ": write failed (disk full?)");
    stream.close();
    if (stream.fail()) Fail(path, ": write failed on close");
  }
  out.Commit();
}

void WriteTextFileAtomic(const std::string& path, const std::string& text) {
  WriteFileAtomic(path, [&](std::ostream& os) { os.write(text.data(), static_cast<std::streamsize>(text.size())); });
}

void EnsureDirectory(const std::string& dir) {
  FF_CHECK(!dir.empty(), "directory path is empty");
  std::error_code ec;
  if (fs::is_directory(dir, ec)) return;
  if (fs::exists(dir, ec)) Fail(dir, ": exists and is not a directory");
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) Fail(dir, ": cannot create directory (", ec.message(), ")");
}

std::string ReadTextFile(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) Fail(path, ": no such file");
  if (fs::is_directory(path, ec)) Fail(path, ": is a directory, expected a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail(path, ": cannot open (", std::strerror(errno), ")");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) Fail(path, ": read error");
  return ss.str();
}

void ForEachDataLine(const std::string& path,
                     const std::function<void(int line_no, const std::string& line)>& fn) {
  std::istringstream in(ReadTextFile(path));
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const std::size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    fn(line_no, line);
  }
}

}  // namespace ff
