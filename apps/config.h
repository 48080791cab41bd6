#pragma once

/// The one YAML loader. Commands read their options structs through `ConfigNode`: each key sets
/// the field of the same name when present, keeps the struct's inline default otherwise, and an
/// unknown key (a typo) is an error. Errors name the file, the line and the key.

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace toch::app {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class ConfigNode {
 public:
  /// Loads `path`; its top level must be a map. Throws `ConfigError`.
  static ConfigNode Load(const std::filesystem::path& path);

  /// Sets `value` from `key` when the key is present. `T` is bool, int, int64_t, uint64_t,
  /// double, std::string or a std::vector of those.
  template <typename T>
  void Get(const std::string& key, T& value) {
    used_->insert(key);
    const YAML::Node child = node_[key];
    if (!child) return;
    try {
      value = child.as<T>();
    } catch (const YAML::Exception&) {
      throw Error(child, key, "has the wrong type");
    }
  }

  /// The nested map `key`; an empty node when absent.
  ConfigNode Child(const std::string& key);

  /// The maps of the list `key`, each named `key[i]` in errors; none when absent. Throws
  /// `ConfigError` when `key` is not a list of maps.
  std::vector<ConfigNode> Items(const std::string& key);

  /// Whether this map has `key`.
  bool Has(const std::string& key) const { return static_cast<bool>(node_[key]); }

  /// Throws `ConfigError` naming every key of this map that no `Get`/`Child` asked for.
  void RejectUnknownKeys() const;

  /// An error at `key` of this map: `file:line: key 'a.b': what`.
  ConfigError Error(const std::string& key, const std::string& what) const;

 private:
  ConfigNode(std::shared_ptr<const std::string> file, YAML::Node node, std::string path);
  ConfigError Error(const YAML::Node& at, const std::string& key, const std::string& what) const;

  std::shared_ptr<const std::string> file_;
  YAML::Node node_;
  std::string path_;
  std::shared_ptr<std::set<std::string>> used_;
};

}  // namespace toch::app
