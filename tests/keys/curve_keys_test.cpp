// CURVE key files: keygen writes a private secret and its public key, reads refuse what is not
// a key, and a pair is never left mismatched.
#include "markerfill/keys/curve_keys.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

namespace markerfill::keys {
namespace {

TEST(CurveKeys, KeygenWritesAPrivateSecretAndItsPublicKey) {
  if (!curve_available()) GTEST_SKIP() << "libzmq without CURVE";
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("markerfill_keys_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string name = (dir / "k").string();
  const auto pair = generate_key_pair();
  ASSERT_TRUE(pair);
  const CurveKeyPair& keys = *pair;
  ASSERT_TRUE(write_key_pair(name, keys, false));
  EXPECT_FALSE(write_key_pair(name, keys, false));  // exists: refused without overwrite
  struct stat info = {};
  ASSERT_EQ(::stat((name + ".key").c_str(), &info), 0);
  EXPECT_EQ(info.st_mode & 0777, 0600U);
  const auto secret = read_key_file(name + ".key");
  const auto pub = read_key_file(name + ".pub");
  ASSERT_TRUE(secret);
  ASSERT_TRUE(pub);
  EXPECT_EQ(*pub, keys.public_z85);
  const auto derived = public_key_of(*secret);
  ASSERT_TRUE(derived);
  EXPECT_EQ(*derived, keys.public_z85);
  {
    std::ofstream bad(dir / "bad.pub");
    bad << "not a key\n";
  }
  EXPECT_FALSE(read_key_list((dir / "bad.pub").string()));
  // The public key file where the secret belongs is refused by name.
  ASSERT_TRUE(read_secret_key_file(name + ".key"));
  const auto swapped = read_secret_key_file(name + ".pub");
  ASSERT_FALSE(swapped);
  EXPECT_NE(swapped.error().message.find("public key"), std::string::npos);
  std::filesystem::remove_all(dir);
}

// keygen NAME beside an existing NAME.pub alone writes nothing (no new NAME.key that would not
// match the old NAME.pub); --force replaces both.
TEST(CurveKeys, KeygenNeverLeavesAMismatchedPair) {
  if (!curve_available()) GTEST_SKIP() << "libzmq without CURVE";
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("markerfill_pair_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string name = (dir / "k").string();
  {
    std::ofstream old(name + ".pub");
    old << "# markerfill CURVE public key (Z85)\n" << std::string(40, 'a') << "\n";
  }
  const auto pair = generate_key_pair();
  ASSERT_TRUE(pair);
  const Expected<void, Error> refused = write_key_pair(name, *pair, false);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find(".pub"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(name + ".key"));
  ASSERT_TRUE(write_key_pair(name, *pair, true));
  const auto secret = read_secret_key_file(name + ".key");
  const auto pub = read_key_file(name + ".pub");
  ASSERT_TRUE(secret && pub);
  EXPECT_EQ(*public_key_of(*secret), *pub);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace markerfill::keys
