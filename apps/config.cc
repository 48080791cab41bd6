#include "config.h"

#include <algorithm>
#include <numeric>
#include <vector>

namespace toch::app {
namespace {

// The number of single-character insertions, deletions and substitutions from `a` to `b`.
size_t EditDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  std::iota(row.begin(), row.end(), size_t{0});
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] != b[j - 1] ? 1 : 0)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

}  // namespace

ConfigNode::ConfigNode(std::shared_ptr<const std::string> file, YAML::Node node, std::string path)
    : file_(std::move(file)),
      node_(std::move(node)),
      path_(std::move(path)),
      used_(std::make_shared<std::set<std::string>>()) {}

ConfigNode ConfigNode::Load(const std::filesystem::path& path) {
  if (!std::filesystem::is_regular_file(path)) {
    throw ConfigError(path.string() + ": no such config file");
  }
  YAML::Node root;
  try {
    root = YAML::LoadFile(path.string());
  } catch (const YAML::Exception& e) {
    throw ConfigError(path.string() + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (root.IsNull()) root = YAML::Node(YAML::NodeType::Map);
  if (!root.IsMap()) throw ConfigError(path.string() + ": the top level must be a map of keys");
  return ConfigNode(std::make_shared<const std::string>(path.string()), root, "");
}

ConfigNode ConfigNode::Child(const std::string& key) {
  used_->insert(key);
  YAML::Node child = node_[key];
  const std::string path = path_.empty() ? key : path_ + "." + key;
  if (!child) return ConfigNode(file_, YAML::Node(YAML::NodeType::Map), path);
  if (!child.IsMap()) throw Error(child, key, "must be a map of keys");
  return ConfigNode(file_, child, path);
}

std::vector<ConfigNode> ConfigNode::Items(const std::string& key) {
  used_->insert(key);
  std::vector<ConfigNode> items;
  YAML::Node list = node_[key];
  if (!list) return items;
  if (!list.IsSequence()) throw Error(list, key, "must be a list");
  const std::string path = path_.empty() ? key : path_ + "." + key;
  for (std::size_t i = 0; i < list.size(); ++i) {
    YAML::Node item = list[i];
    if (!item.IsMap())
      throw Error(item, key, "must be a list of maps (item " + std::to_string(i) + ")");
    items.push_back(ConfigNode(file_, item, path + "[" + std::to_string(i) + "]"));
  }
  return items;
}

void ConfigNode::RejectUnknownKeys() const {
  for (const auto& entry : node_) {
    const auto key = entry.first.as<std::string>();
    if (used_->count(key)) continue;
    std::string what = "is not a known key";
    const auto closest = std::min_element(
        used_->begin(), used_->end(),
        [&](const auto& x, const auto& y) { return EditDistance(key, x) < EditDistance(key, y); });
    if (closest != used_->end() && EditDistance(key, *closest) <= 2) {
      what += " (did you mean '" + *closest + "'?)";
    }
    if (!used_->empty()) {
      std::string keys;
      for (const std::string& known : *used_) keys += (keys.empty() ? "" : ", ") + known;
      what += ". The keys here are " + keys + " (each is documented in the shipped files under " +
              "configs/)";
    }
    throw Error(entry.first, key, what);
  }
}

ConfigError ConfigNode::Error(const std::string& key, const std::string& what) const {
  const YAML::Node child = node_[key];
  return child ? Error(child, key, what) : Error(node_, key, what);
}

ConfigError ConfigNode::Error(const YAML::Node& at, const std::string& key,
                              const std::string& what) const {
  const std::string full = path_.empty() ? key : path_ + "." + key;
  return ConfigError(*file_ + ":" + std::to_string(at.Mark().line + 1) + ": key '" + full + "' " +
                     what);
}

}  // namespace toch::app
