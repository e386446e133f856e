#include "ff/io/atomic_file.h"

#include <filesystem>
#include <stdexcept>

#include <gtest/gtest.h>

#include "ff/core/error.h"
#include "testing/testing.h"

namespace ff {
namespace {

namespace fs = std::filesystem;

std::size_t CountFiles(const std::string& dir) {
  std::size_t n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

TEST(AtomicFile, WritesAndReplaces) {
  const std::string dir = testing::ScratchDir("atomic_write");
  const std::string path = dir + "/a.txt";
  WriteTextFileAtomic(path, "first");
  EXPECT_EQ(ReadTextFile(path), "first");
  WriteTextFileAtomic(path, "second");
  EXPECT_EQ(ReadTextFile(path), "second");
  EXPECT_EQ(CountFiles(dir), 1u);  // no temporaries left
}

TEST(AtomicFile, ThrowingWriterLeavesNoFile) {
  const std::string dir = testing::ScratchDir("atomic_throw");
  const std::string path = dir + "/out.bin";
  EXPECT_THROW(WriteFileAtomic(path,
                               [](std::ostream& os) {
                                 os << "partial";
                                 throw std::runtime_error("writer failed");
                               }),
               std::runtime_error);
  EXPECT_FALSE(fs::exists(path));
  EXPECT_EQ(CountFiles(dir), 0u);
}

TEST(AtomicFile, ThrowingWriterKeepsOldFile) {
  const std::string dir = testing::ScratchDir("atomic_keep");
  const std::string path = dir + "/out.txt";
  WriteTextFileAtomic(path, "old");
  EXPECT_THROW(WriteFileAtomic(path, [](std::ostream&) { Fail("boom"); }), Error);
  EXPECT_EQ(ReadTextFile(path), "old");
  EXPECT_EQ(CountFiles(dir), 1u);
}

TEST(AtomicFile, OutputPathRemovesUncommittedTemp) {
  const std::string dir = testing::ScratchDir("atomic_path");
  const std::string path = dir + "/x.png";
  {
    AtomicOutputPath out(path);
    EXPECT_NE(out.temp_path(), path);
    WriteTextFileAtomic(out.temp_path(), "data");
    EXPECT_TRUE(fs::exists(out.temp_path()));
  }
  EXPECT_EQ(CountFiles(dir), 0u);
  {
    AtomicOutputPath out(path);
    WriteTextFileAtomic(out.temp_path(), "data");
    out.Commit();
  }
  EXPECT_EQ(ReadTextFile(path), "data");
  EXPECT_EQ(CountFiles(dir), 1u);
}

TEST(AtomicFile, MissingDirectoryIsAClearError) {
  const std::string dir = testing::ScratchDir("atomic_missing");
  try {
    WriteTextFileAtomic(dir + "/no/such/dir/f.txt", "x");
    FAIL() << "expected ff::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no/such/dir/f.txt"), std::string::npos) << e.what();
  }
}

TEST(AtomicFile, EnsureDirectory) {
  const std::string dir = testing::ScratchDir("ensure_dir");
  EnsureDirectory(dir + "/a/b");
  EXPECT_TRUE(fs::is_directory(dir + "/a/b"));
  EnsureDirectory(dir + "/a/b");  // idempotent
  WriteTextFileAtomic(dir + "/file", "x");
  EXPECT_THROW(EnsureDirectory(dir + "/file"), Error);
}

TEST(AtomicFile, ReadTextFileMissing) {
  try {
    ReadTextFile("/nonexistent/ff/file.txt");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/ff/file.txt: no such file"), std::string::npos);
  }
}

}  // namespace
}  // namespace ff
