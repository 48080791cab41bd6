#include "service_config.h"

namespace toch::app {

service::ServiceOptions LoadServiceOptions(ConfigNode& root, const RefinerConfig& refiner) {
  service::ServiceOptions s;
  ConfigNode input = root.Child("input");
  input.Get("endpoint", s.input);
  input.Get("bind", s.input_bind);
  input.RejectUnknownKeys();
  ConfigNode output = root.Child("output");
  output.Get("endpoint", s.output);
  output.Get("bind", s.output_bind);
  output.RejectUnknownKeys();
  root.Get("stats_interval_s", s.stats_interval_s);
  if (!(s.stats_interval_s > 0.0)) throw root.Error("stats_interval_s", "must be positive");
  ConfigNode streams = root.Child("service");
  streams.Get("workers", s.workers);
  std::string queue = "latest";
  streams.Get("queue", queue);
  const std::optional<service::QueuePolicy> policy = service::ParseQueuePolicy(queue);
  if (!policy) {
    throw streams.Error("queue", "is '" + queue + "'; expected 'latest' (live) or 'all' (replay)");
  }
  s.queue = *policy;
  std::string method = "refiner";
  streams.Get("method", method);
  const std::optional<service::StreamMethod> parsed = service::ParseStreamMethod(method);
  if (!parsed) {
    throw streams.Error("method", "is '" + method +
                                      "'; expected 'refiner' (the product) or 'one_euro' (the "
                                      "baseline: a One Euro filter only)");
  }
  s.method = *parsed;
  streams.Get("queue_capacity", s.queue_capacity);
  streams.Get("max_streams", s.max_streams);
  streams.Get("stream_idle_s", s.stream_idle_s);
  double max_message_mib = static_cast<double>(s.max_message_bytes) / (1 << 20);
  streams.Get("max_message_mib", max_message_mib);
  if (!(max_message_mib > 0.0)) throw streams.Error("max_message_mib", "must be positive");
  s.max_message_bytes = static_cast<std::int64_t>(max_message_mib * (1 << 20));
  ConfigNode shard = streams.Child("shard");
  shard.Get("index", s.shard.index);
  shard.Get("count", s.shard.count);
  shard.RejectUnknownKeys();
  streams.RejectUnknownKeys();
  ConfigNode security = root.Child("security");
  ConfigNode curve = security.Child("curve");
  bool curve_enabled = false;
  curve.Get("enabled", curve_enabled);
  std::string secret_key_file, authorized_keys_dir;
  curve.Get("secret_key_file", secret_key_file);
  curve.Get("authorized_keys_dir", authorized_keys_dir);
  curve.RejectUnknownKeys();
  security.RejectUnknownKeys();
  if (curve_enabled) {
    if (secret_key_file.empty()) {
      throw curve.Error("secret_key_file",
                        "is needed with enabled: true; make a key pair with `toch keygen --out "
                        "keys/service` and name keys/service.key_secret");
    }
    s.curve = transports::CurveOptions::Server(secret_key_file, authorized_keys_dir);
  }
  s.object_points = refiner.num_points;
  s.object_seed = refiner.sample_seed;
  if (Status st = s.Validate(); !st.ok()) throw root.Error("service", st.message());
  return s;
}

RefinerConfig LoadRefinerOfLiveConfig(const std::string& path) {
  ConfigNode root = ConfigNode::Load(path);
  RefinerConfig refiner = LoadRefinerConfig(root, path);
  LoadServiceOptions(root, refiner);
  root.RejectUnknownKeys();
  return refiner;
}

}  // namespace toch::app
