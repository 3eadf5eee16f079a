// Checkpoint save (atomic: temporary file, fsync, rename), load, and the strict state-dict check.
#include "nn/checkpoint.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <string_view>
#include <unordered_map>
#include <unordered_set>

#include "tensor/check.h"
#include "tensor/hdf5.h"

namespace pm::nn {

namespace {

constexpr const char* kStateDict = "/state_dict";
constexpr const char* kOptimizer = "/optimizer";
constexpr size_t kMaxListed = 20;

// Keys become HDF5 link names inside one group: a '/' would silently nest groups and "." / ".." are
// not names at all.
void check_key(const std::string& path, const char* group, const std::string& key) {
  PM_CHECK(!key.empty() && key != "." && key != ".." && key.find('/') == std::string::npos, path,
           ": cannot save key '", key, "' in ", group, ": expected a non-empty name without '/'");
}

void write_tensors(h5::File& f, const char* group, const std::vector<std::pair<std::string, Tensor>>& tensors) {
  f.create_group(group);
  for (const auto& [key, t] : tensors) f.write(std::string(group) + "/" + key, t);
}

std::vector<std::pair<std::string, Tensor>> read_tensors(const h5::File& f, const char* group) {
  const auto subgroups = f.list_groups(group);
  PM_CHECK(subgroups.empty(), f.path(), ": ", group, " holds groups (", subgroups.front(),
           "/ ...), expected only datasets named by their full key");
  std::vector<std::pair<std::string, Tensor>> out;
  for (const auto& key : f.list(group)) out.emplace_back(key, f.read_tensor(std::string(group) + "/" + key));
  return out;
}

void fsync_path(const std::string& path, int flags) {
  const int fd = ::open(path.c_str(), flags);
  PM_CHECK(fd >= 0, "cannot open ", path, " to fsync it: ", std::strerror(errno));
  const int r = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  PM_CHECK(r == 0, "fsync of ", path, " failed: ", std::strerror(err));
}

std::string listing(const std::vector<std::string>& items, std::string_view sep) {
  std::string s;
  for (size_t i = 0; i < items.size() && i < kMaxListed; ++i) {
    if (i) s += sep;
    s += items[i];
  }
  if (items.size() > kMaxListed)
    s += std::string(sep) + "and " + std::to_string(items.size() - kMaxListed) + " more";
  return s;
}

}  // namespace

void save_checkpoint(const std::string& path, const Checkpoint& ckpt) {
  // Checked before any file exists, so a bad argument never touches the disk.
  PM_CHECK(ckpt.config.is_object(), "save_checkpoint: ", path, ": config must be a JSON object, got ",
           ckpt.config.type_name());
  for (const auto& kv : ckpt.state_dict) check_key(path, kStateDict, kv.first);
  for (const auto& kv : ckpt.optimizer) check_key(path, kOptimizer, kv.first);

  // Same directory as the target, so the final rename stays on one file system and is atomic; the
  // pid keeps two processes saving the same path from sharing a temporary.
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  try {
    {
      h5::File f = h5::File::create(tmp);
      f.set_deflate(ckpt.deflate);
      write_tensors(f, kStateDict, ckpt.state_dict);
      if (!ckpt.optimizer.empty()) write_tensors(f, kOptimizer, ckpt.optimizer);
      f.set_attr("/", "config", ckpt.config.dump());
      if (ckpt.step >= 0) f.set_attr("/", "step", ckpt.step);
      f.flush();
      f.close();
    }
    // H5Fflush hands data to the OS; fsync gets it onto the disk before the rename publishes it.
    fsync_path(tmp, O_RDONLY);
    std::filesystem::rename(tmp, path);
  } catch (const std::exception& e) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw Error("save_checkpoint: could not write " + path + " (any previous file there is unchanged): " +
                e.what());
  }
  // Makes the rename itself durable. The new checkpoint is already in place, so a failure here is
  // not reported: there is nothing to roll back.
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  try {
    fsync_path(dir.empty() ? "." : dir.string(), O_RDONLY | O_DIRECTORY);
  } catch (const Error&) {
  }
}

Checkpoint load_checkpoint(const std::string& path) {
  h5::File f = h5::File::open(path);
  Checkpoint ckpt;
  ckpt.state_dict = read_tensors(f, kStateDict);

  PM_CHECK(f.has_attr("/", "config"), path, ": no root attribute 'config' (the model config as JSON), found: ",
           f.attr_names("/").empty() ? std::string("none") : listing(f.attr_names("/"), ", "));
  const std::string text = f.get_attr<std::string>("/", "config");
  try {
    ckpt.config = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    throw Error(path + ": root attribute 'config' is not valid JSON: " + e.what());
  }
  PM_CHECK(ckpt.config.is_object(), path, ": root attribute 'config' is a JSON ", ckpt.config.type_name(),
           ", expected an object");

  if (f.exists(kOptimizer)) ckpt.optimizer = read_tensors(f, kOptimizer);
  if (f.has_attr("/", "step")) ckpt.step = f.get_attr<int64_t>("/", "step");
  return ckpt;
}

void check_state_dict(const std::vector<std::pair<std::string, Shape>>& expected, const Checkpoint& ckpt,
                      const std::string& path, const std::vector<std::string>& optional_keys) {
  std::unordered_map<std::string, Shape> have;
  for (const auto& [key, t] : ckpt.state_dict) have.emplace(key, t.defined() ? t.shape() : Shape{});
  const std::unordered_set<std::string> optional(optional_keys.begin(), optional_keys.end());
  std::unordered_set<std::string> wanted;

  std::vector<std::string> missing, mismatched, unexpected;
  for (const auto& [key, shape] : expected) {
    wanted.insert(key);
    const auto it = have.find(key);
    if (it == have.end()) {
      if (!optional.contains(key)) missing.push_back(key);
    } else if (it->second != shape) {
      mismatched.push_back(key + ": expected " + shape.str() + ", got " + it->second.str());
    }
  }
  for (const auto& kv : ckpt.state_dict)
    if (!wanted.contains(kv.first)) unexpected.push_back(kv.first);
  if (missing.empty() && unexpected.empty() && mismatched.empty()) return;

  auto count = [](size_t n, const char* one, const char* many) {
    return std::to_string(n) + " " + (n == 1 ? one : many);
  };
  std::string msg = path + ": state dict does not match the model (" +
                    count(missing.size(), "missing key", "missing keys") + ", " +
                    count(unexpected.size(), "unexpected key", "unexpected keys") + ", " +
                    count(mismatched.size(), "shape mismatch", "shape mismatches") + ")";
  if (!missing.empty()) msg += "\n  missing keys: " + listing(missing, ", ");
  if (!unexpected.empty()) msg += "\n  unexpected keys: " + listing(unexpected, ", ");
  if (!mismatched.empty()) msg += "\n  shape mismatches: " + listing(mismatched, "; ");
  throw Error(msg);
}

}  // namespace pm::nn
