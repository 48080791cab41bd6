#include "toch/filter/network.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <utility>

namespace toch::filter {
namespace {

Status CheckWidths(const std::string& name, const std::vector<int>& widths) {
  if (widths.empty()) {
    return Status::Error("NetworkOptions::" + name +
                         " is empty. Violated constraint: at least one "
                         "block");
  }
  for (size_t i = 0; i < widths.size(); ++i) {
    if (widths[i] <= 0) {
      return ViolatedConstraint("NetworkOptions::" + name + "[" + std::to_string(i) + "]",
                                widths[i], "> 0");
    }
  }
  return Status::Ok();
}

Status CheckPositive(const std::string& name, int value) {
  if (value > 0) return Status::Ok();
  return ViolatedConstraint("NetworkOptions::" + name, value, "> 0");
}

}  // namespace

std::string_view NetworkVariantName(NetworkVariant variant) {
  return variant == NetworkVariant::kOffline ? "offline" : "streaming";
}

std::optional<NetworkVariant> ParseNetworkVariant(std::string_view name) {
  if (name == "offline") return NetworkVariant::kOffline;
  if (name == "streaming") return NetworkVariant::kStreaming;
  return std::nullopt;
}

Status NetworkOptions::Validate() const {
  for (const auto& [name, widths] : {std::pair{"encoder_widths", &encoder_widths},
                                     std::pair{"decoder_widths", &decoder_widths}}) {
    if (Status s = CheckWidths(name, *widths); !s.ok()) return s;
  }
  for (const auto& [name, value] :
       {std::pair{"encoder_gru_hidden", encoder_gru_hidden}, std::pair{"latent_dim", latent_dim},
        std::pair{"decoder_gru_hidden", decoder_gru_hidden}, std::pair{"head_width", head_width},
        std::pair{"encoder_points", encoder_points}, std::pair{"query_points", query_points}}) {
    if (Status s = CheckPositive(name, value); !s.ok()) return s;
  }
  if (!std::isfinite(query_radius) || query_radius < 0.0) {
    return ViolatedConstraint("NetworkOptions::query_radius", query_radius, "finite and >= 0");
  }
  if (!(trace_decay >= 0.0 && trace_decay < 1.0)) {
    return ViolatedConstraint("NetworkOptions::trace_decay", trace_decay, "in [0, 1)");
  }
  if (trace_decay > 0.0 && !decoder_reads_input) {
    return Status::Error(
        "NetworkOptions::trace_decay > 0 needs decoder_reads_input (the trace is residual on the "
        "input)");
  }
  return Status::Ok();
}

std::string NetworkOptions::ToJson() const {
  nlohmann::json json = {
      {"variant", std::string(NetworkVariantName(variant))},
      {"encoder_widths", encoder_widths},
      {"encoder_gru_hidden", encoder_gru_hidden},
      {"latent_dim", latent_dim},
      {"decoder_gru_hidden", decoder_gru_hidden},
      {"decoder_widths", decoder_widths},
      {"head_width", head_width},
      {"decoder_reads_input", decoder_reads_input},
      {"trace_decay", trace_decay},
      {"encoder_points", encoder_points},
      {"query_points", query_points},
      {"query_radius", query_radius},
  };
  if (!hand_fingerprint.empty()) json["hand_fingerprint"] = hand_fingerprint;
  return json.dump();
}

NetworkOptions NetworkOptions::FromJson(const std::string& text) {
  NetworkOptions options;
  nlohmann::json json;
  try {
    json = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(std::string("network options: malformed JSON: ") + e.what());
  }
  const auto get = [&json](const char* key, auto& value) {
    if (!json.contains(key)) throw std::invalid_argument(std::string("network options: no ") + key);
    try {
      json.at(key).get_to(value);
    } catch (const nlohmann::json::exception&) {
      throw std::invalid_argument(std::string("network options: ") + key + " has the wrong type");
    }
  };
  std::string variant;
  get("variant", variant);
  const std::optional<NetworkVariant> parsed = ParseNetworkVariant(variant);
  if (!parsed) throw std::invalid_argument("network options: unknown variant '" + variant + "'");
  options.variant = *parsed;
  get("encoder_widths", options.encoder_widths);
  get("encoder_gru_hidden", options.encoder_gru_hidden);
  get("latent_dim", options.latent_dim);
  get("decoder_gru_hidden", options.decoder_gru_hidden);
  get("decoder_widths", options.decoder_widths);
  get("head_width", options.head_width);
  // Absent in weights written before the option existed: the authors' decoder.
  if (json.contains("decoder_reads_input")) get("decoder_reads_input", options.decoder_reads_input);
  if (json.contains("trace_decay")) get("trace_decay", options.trace_decay);
  get("encoder_points", options.encoder_points);
  get("query_points", options.query_points);
  get("query_radius", options.query_radius);
  if (json.contains("hand_fingerprint")) get("hand_fingerprint", options.hand_fingerprint);
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  return options;
}

NetworkOptions ScaledWidths(const NetworkOptions& options, double fraction) {
  const auto scale = [fraction](int width) {
    return std::max(4, static_cast<int>(std::lround(width * fraction)));
  };
  NetworkOptions scaled = options;
  for (int& w : scaled.encoder_widths) w = scale(w);
  for (int& w : scaled.decoder_widths) w = scale(w);
  scaled.head_width = scale(options.head_width);
  return scaled;
}

ObjectGeometry ObjectGeometry::FromSamples(const Mesh& mesh, const SurfaceSamples& samples,
                                           int num_points) {
  const int n = std::min(num_points, samples.size());
  return FromPoints(mesh, samples.points.topRows(n), samples.normals.topRows(n));
}

ObjectGeometry ObjectGeometry::FromPoints(const Mesh& mesh, Points3f points, Points3f normals) {
  ObjectGeometry geometry;
  geometry.points = std::move(points);
  geometry.normals = std::move(normals);
  const Eigen::RowVector3f lo = mesh.vertices.colwise().minCoeff();
  const Eigen::RowVector3f hi = mesh.vertices.colwise().maxCoeff();
  geometry.centre = (0.5f * (lo + hi)).transpose();
  geometry.radius =
      (mesh.vertices.rowwise() - geometry.centre.transpose()).rowwise().norm().maxCoeff();
  return geometry;
}

}  // namespace toch::filter
