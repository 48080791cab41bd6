#include "toch/replay/synth_report.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace toch::replay {
namespace {

constexpr double kLimitMm = 1.0;

/// The nearest-rank percentile `q` (in [0, 1]) of `values`; 0 for none.
double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const auto rank = static_cast<std::size_t>(std::ceil(q * static_cast<double>(values.size())));
  return values[std::min(values.size() - 1, rank == 0 ? 0 : rank - 1)];
}

GraspTypeFigures Figures(const std::string& name, const std::vector<const GraspRecord*>& records) {
  GraspTypeFigures f;
  f.type = name;
  f.count = static_cast<int>(records.size());
  std::vector<double> hand_in, object_in, self;
  long contact_vertices = 0, dorsal_vertices = 0, segments = 0;
  for (const GraspRecord* r : records) {
    const GraspQuality& q = r->quality;
    f.regrasps += r->regrasped;
    f.palm_contact += q.palm_contact;
    f.force_closure += q.force_closure;
    segments += q.num_touching_segments;
    contact_vertices += q.num_contact_vertices;
    dorsal_vertices += q.num_dorsal_contact_vertices;
    f.dorsal_grasps += q.num_dorsal_contact_vertices > 0;
    hand_in.push_back(1000.0 * q.hand_in_object_m);
    object_in.push_back(1000.0 * q.object_in_hand_m);
    self.push_back(1000.0 * q.self_penetration_m);
    f.intersection_over_1mm += std::max(hand_in.back(), object_in.back()) > kLimitMm;
    f.self_over_1mm += self.back() > kLimitMm;
  }
  if (f.count > 0) f.mean_touching_segments = static_cast<double>(segments) / f.count;
  if (contact_vertices > 0) {
    f.palmar_share = 1.0 - static_cast<double>(dorsal_vertices) / contact_vertices;
  }
  const auto max_of = [](const std::vector<double>& v) {
    return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end());
  };
  f.hand_in_object_max_mm = max_of(hand_in);
  f.hand_in_object_p99_mm = Percentile(hand_in, 0.99);
  f.object_in_hand_max_mm = max_of(object_in);
  f.object_in_hand_p99_mm = Percentile(object_in, 0.99);
  f.self_max_mm = max_of(self);
  f.self_p99_mm = Percentile(self, 0.99);
  return f;
}

std::string Fixed(double v, int digits) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << v;
  return s.str();
}

std::string Rate(int n, int count) {
  if (count == 0) return "-";
  return std::to_string(n) + " (" + Fixed(100.0 * n / count, 0) + " %)";
}

}  // namespace

std::vector<GraspTypeFigures> SummariseGrasps(const std::vector<GraspRecord>& records) {
  std::vector<GraspTypeFigures> rows;
  std::vector<const GraspRecord*> all;
  for (GraspType type : AllGraspTypes()) {
    std::vector<const GraspRecord*> of_type;
    for (const GraspRecord& r : records) {
      if (r.type == type) of_type.push_back(&r);
    }
    if (!of_type.empty()) rows.push_back(Figures(GraspTypeName(type), of_type));
    all.insert(all.end(), of_type.begin(), of_type.end());
  }
  rows.push_back(Figures("all", all));
  return rows;
}

std::string GraspReportMarkdown(const std::map<std::string, std::vector<GraspRecord>>& by_split) {
  std::ostringstream md;
  for (const auto& [split, records] : by_split) {
    md << "### " << split << " (" << records.size() << " grasps)\n\n"
       << "| grasp | count | regrasps | palm contact | force closure | touching segments | palmar contacts "
          "| dorsal grasps | hand in object max / p99 mm | object in hand max / p99 mm | "
          "self-penetration max / p99 mm | > 1 mm (intersection / self) |\n"
       << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const GraspTypeFigures& f : SummariseGrasps(records)) {
      md << "| " << f.type << " | " << f.count << " | " << f.regrasps << " | "
         << Rate(f.palm_contact, f.count) << " | "
         << Rate(f.force_closure, f.count) << " | " << Fixed(f.mean_touching_segments, 1) << " | "
         << Fixed(100.0 * f.palmar_share, 1) << " % | " << f.dorsal_grasps << " | "
         << Fixed(f.hand_in_object_max_mm, 2) << " / " << Fixed(f.hand_in_object_p99_mm, 2)
         << " | " << Fixed(f.object_in_hand_max_mm, 2) << " / "
         << Fixed(f.object_in_hand_p99_mm, 2) << " | " << Fixed(f.self_max_mm, 2) << " / "
         << Fixed(f.self_p99_mm, 2) << " | " << f.intersection_over_1mm << " / "
         << f.self_over_1mm << " |\n";
    }
    md << "\n";
  }
  return md.str();
}

void WriteGraspReport(const std::filesystem::path& out_dir,
                      const std::map<std::string, std::vector<GraspRecord>>& by_split) {
  nlohmann::json json = nlohmann::json::object();
  for (const auto& [split, records] : by_split) {
    nlohmann::json rows = nlohmann::json::array();
    for (const GraspTypeFigures& f : SummariseGrasps(records)) {
      rows.push_back({{"grasp", f.type},
                      {"count", f.count},
                      {"regrasps", f.regrasps},
                      {"palm_contact", f.palm_contact},
                      {"force_closure", f.force_closure},
                      {"mean_touching_segments", f.mean_touching_segments},
                      {"palmar_contact_share", f.palmar_share},
                      {"dorsal_grasps", f.dorsal_grasps},
                      {"hand_in_object_max_mm", f.hand_in_object_max_mm},
                      {"hand_in_object_p99_mm", f.hand_in_object_p99_mm},
                      {"object_in_hand_max_mm", f.object_in_hand_max_mm},
                      {"object_in_hand_p99_mm", f.object_in_hand_p99_mm},
                      {"intersection_over_1mm", f.intersection_over_1mm},
                      {"self_penetration_max_mm", f.self_max_mm},
                      {"self_penetration_p99_mm", f.self_p99_mm},
                      {"self_penetration_over_1mm", f.self_over_1mm}});
    }
    nlohmann::json sequences = nlohmann::json::array();
    for (const GraspRecord& r : records) {
      const GraspQuality& q = r.quality;
      sequences.push_back({{"id", r.sequence},
                           {"grasp", GraspTypeName(r.type)},
                           {"palm_contact", q.palm_contact},
                           {"force_closure", q.force_closure},
                           {"thumb_opposition", q.thumb_opposition},
                           {"touching_segments", q.num_touching_segments},
                           {"contact_vertices", q.num_contact_vertices},
                           {"dorsal_contact_vertices", q.num_dorsal_contact_vertices},
                           {"hand_in_object_mm", 1000.0 * q.hand_in_object_m},
                           {"object_in_hand_mm", 1000.0 * q.object_in_hand_m},
                           {"self_penetration_mm", 1000.0 * q.self_penetration_m}});
    }
    json[split] = {{"by_grasp", rows}, {"sequences", sequences}};
  }
  const auto write = [](const std::filesystem::path& path, const std::string& text) {
    std::ofstream out(path);
    out << text;
    if (!out) throw std::runtime_error(path.string() + ": cannot write the grasp report");
  };
  write(out_dir / "synth_report.json", json.dump(2) + "\n");
  write(out_dir / "synth_report.md", "# Grasps of the synthetic dataset\n\n" +
                                         GraspReportMarkdown(by_split));
}

}  // namespace toch::replay
