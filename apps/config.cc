#include "config.h"

namespace toch::app {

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

void ConfigNode::RejectUnknownKeys() const {
  for (const auto& entry : node_) {
    const auto key = entry.first.as<std::string>();
    if (!used_->count(key)) throw Error(entry.first, key, "is not a known key");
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
