#include "toch/replay/dataset.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>
#include <thread>

#include "random.h"
#include "toch/core/mesh_repair.h"
#include "toch/core/metrics.h"

namespace toch::replay {
namespace {

constexpr const char* kSplitNames[3] = {"train", "val", "test"};
/// Seeds derived for a sequence that found no grasp, before the dataset gives up.
constexpr int kMaxSequenceRetries = 60;
/// Seeds tried with a sequence's drawn grasp type before the type is drawn anew with each seed.
constexpr int kSameTypeRetries = 12;

std::string Padded(int value, int width) {
  std::string s = std::to_string(value);
  return std::string(static_cast<std::size_t>(std::max(0, width - static_cast<int>(s.size()))),
                     '0') +
         s;
}

std::uint64_t NameHash(const std::string& name) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a.
  for (char c : name) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ull;
  return h;
}

/// One sequence to generate.
struct Job {
  int split = 0;
  int index = 0;
  std::string id;
  const GraspTarget* target = nullptr;
};

/// The articulation sigma of the set `name`, or null when there is none.
nlohmann::json SigmaOf(const std::vector<NoiseSet>& sets, const std::string& name) {
  for (const NoiseSet& set : sets) {
    if (set.name == name) return set.articulation_sigma_rad;
  }
  return nullptr;
}

}  // namespace

Status DatasetOptions::Validate() const {
  const SplitOptions* splits[3] = {&train, &val, &test};
  for (int s = 0; s < 3; ++s) {
    const std::string prefix = std::string("DatasetOptions::") + kSplitNames[s] + ".";
    const SplitOptions& split = *splits[s];
    if (split.num_sequences < 0) {
      return ViolatedConstraint(prefix + "num_sequences", split.num_sequences, ">= 0");
    }
    if (split.objects_per_family < 1) {
      return ViolatedConstraint(prefix + "objects_per_family", split.objects_per_family, ">= 1");
    }
    for (const std::string& family : split.families) {
      if (!ParseObjectFamily(family)) {
        return ViolatedConstraint(
            prefix + "families", "'" + family + "'",
            "each is one of sphere, ellipsoid, rounded_box, cylinder, capsule, cone, "
            "torus, mug, bottle, bowl");
      }
    }
    const bool has_user_meshes = !user_meshes.empty() && user_mesh_split == kSplitNames[s];
    if (split.num_sequences > 0 && split.families.empty() && !has_user_meshes) {
      return ViolatedConstraint(prefix + "families", "[]", "non-empty when num_sequences > 0");
    }
  }
  if (user_mesh_split != "train" && user_mesh_split != "val" && user_mesh_split != "test") {
    return ViolatedConstraint("DatasetOptions::user_mesh_split", "'" + user_mesh_split + "'",
                              "one of train, val, test");
  }
  if (noise_sets.empty()) {
    return ViolatedConstraint("DatasetOptions::noise_sets", "[]", "at least one set");
  }
  std::set<std::string> names;
  for (const NoiseSet& set : noise_sets) {
    if (const Status s = set.Validate(); !s.ok()) return s;
    if (!names.insert(set.name).second) {
      return ViolatedConstraint("DatasetOptions::noise_sets", "'" + set.name + "'",
                                "set names are unique");
    }
    if (set.name.find_first_of("/\\") != std::string::npos || set.name == "." || set.name == "..") {
      return ViolatedConstraint("DatasetOptions::noise_sets", "'" + set.name + "'",
                                "a set name is a plain folder name");
    }
  }
  if (mpjpe_frame_stride < 1) {
    return ViolatedConstraint("DatasetOptions::mpjpe_frame_stride", mpjpe_frame_stride, ">= 1");
  }
  if (num_threads < 0) {
    return ViolatedConstraint("DatasetOptions::num_threads", num_threads, ">= 0");
  }
  return sequence.Validate();
}

DatasetSummary GenerateDataset(const DatasetOptions& options, const HandModel& model,
                               const std::filesystem::path& out_dir,
                               const std::function<void(int, int)>& progress) {
  if (const Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
  const auto start = std::chrono::steady_clock::now();
  namespace fs = std::filesystem;
  fs::create_directories(out_dir / "objects");

  // Objects, split by split.
  const RayDevice device;
  const SplitOptions* splits[3] = {&options.train, &options.val, &options.test};
  std::vector<std::unique_ptr<GraspTarget>> targets;
  std::vector<std::vector<const GraspTarget*>> split_targets(3);
  std::vector<std::string> target_split;
  std::map<std::string, int> family_count;
  std::set<std::string> ids;
  for (int s = 0; s < 3; ++s) {
    if (splits[s]->num_sequences == 0) continue;
    for (const std::string& name : splits[s]->families) {
      const ObjectFamily family = *ParseObjectFamily(name);
      for (int k = 0; k < splits[s]->objects_per_family; ++k) {
        const int n = family_count[name]++;
        SynthObject object = MakeObject(family, MixSeed(options.seed, NameHash(name) + n));
        object.id = name + "_" + Padded(n, 3);
        ids.insert(object.id);
        targets.push_back(std::make_unique<GraspTarget>(device, std::move(object)));
        split_targets[s].push_back(targets.back().get());
        target_split.push_back(kSplitNames[s]);
      }
    }
  }
  const int user_split = options.user_mesh_split == "train" ? 0
                         : options.user_mesh_split == "val" ? 1
                                                            : 2;
  for (const fs::path& path : options.user_meshes) {
    SynthObject object;
    object.family = "mesh";
    object.mesh = ReadObjectMesh(path);
    const Eigen::RowVector3f extent =
        object.mesh.vertices.colwise().maxCoeff() - object.mesh.vertices.colwise().minCoeff();
    if (extent.maxCoeff() > 1.0f) {
      throw std::runtime_error(path.string() + ": the mesh is " +
                               std::to_string(extent.maxCoeff()) +
                               " units across; meshes must be in metres (graspable, < 1 m)");
    }
    std::string id = path.stem().string();
    for (int k = 2; ids.count(id) > 0; ++k) id = path.stem().string() + "_" + std::to_string(k);
    object.id = id;
    ids.insert(id);
    targets.push_back(std::make_unique<GraspTarget>(device, std::move(object)));
    if (splits[user_split]->num_sequences > 0)
      split_targets[user_split].push_back(targets.back().get());
    target_split.push_back(kSplitNames[user_split]);
  }
  for (const auto& target : targets) {
    WriteMesh(out_dir / "objects" / (target->object().id + ".ply"), target->object().mesh);
  }

  // Sequences.
  std::vector<Job> jobs;
  for (int s = 0; s < 3; ++s) {
    for (int i = 0; i < splits[s]->num_sequences; ++i) {
      Job job;
      job.split = s;
      job.index = i;
      job.id = std::string(kSplitNames[s]) + "_" + Padded(i, 5);
      job.target = split_targets[s][static_cast<std::size_t>(i) % split_targets[s].size()];
      jobs.push_back(job);
    }
    for (const NoiseSet& set : options.noise_sets) {
      if (splits[s]->num_sequences > 0) fs::create_directories(out_dir / kSplitNames[s] / set.name);
    }
  }

  const SequenceSynthesizer synthesizer(model, options.sequence);
  std::vector<nlohmann::json> sequence_entries(jobs.size());
  DatasetSummary summary;
  // Per job, the sum and count of the MPJPE of each set, summed in job order after the workers
  // finish so that the manifest does not depend on the threads' timing.
  std::vector<std::map<std::string, std::pair<double, std::int64_t>>> job_mpjpe(jobs.size());
  std::vector<GraspRecord> job_grasps(jobs.size());
  std::mutex mutex;
  std::atomic<std::size_t> next{0};
  std::atomic<bool> failed{false};
  std::string failure;
  int done = 0;

  const auto work = [&] {
    try {
      for (std::size_t j = next++; j < jobs.size() && !failed; j = next++) {
        const Job& job = jobs[j];
        const std::uint64_t base_seed =
            MixSeed(MixSeed(options.seed, 1000003ull * (job.split + 1)), job.index);
        // The type is drawn once, so that the types that are harder to plan keep their
        // share; an object that does not admit it after `kSameTypeRetries` seeds takes any.
        const GraspType type = synthesizer.DrawGraspType(MixSeed(base_seed, kMaxSequenceRetries));
        std::optional<SyntheticSequence> sequence;
        std::uint64_t seed = base_seed;
        for (int retry = 0; retry < kMaxSequenceRetries && !sequence; ++retry) {
          seed = MixSeed(base_seed, retry);
          sequence = synthesizer.Generate(*job.target, job.id, seed,
                                          retry < kSameTypeRetries
                                              ? std::optional<GraspType>(type)
                                              : std::nullopt);
        }
        if (!sequence) {
          throw std::runtime_error("no acceptable grasp of object '" + job.target->object().id +
                                   "' in " + std::to_string(kMaxSequenceRetries) +
                                   " seeds; is it graspable (3-25 cm)?");
        }
        const SynthObject& object = job.target->object();
        RecordingHeader header;
        header.fps = options.sequence.fps;
        header.seed = seed;
        header.split = kSplitNames[job.split];
        header.object_id = object.id;
        header.object_mesh = "objects/" + object.id + ".ply";
        header.object_num_vertices = object.mesh.num_vertices();
        header.object_num_faces = object.mesh.num_faces();
        header.grasp = GraspTypeName(sequence->grasp);
        DescribePhases(*sequence, header);
        header.source = std::string("toch synth: family=") + object.family +
                        " grasp=" + header.grasp + " side=" + std::string(SideName(sequence->side));
        std::map<std::string, std::pair<double, std::int64_t>> local;
        for (std::size_t k = 0; k < options.noise_sets.size(); ++k) {
          const NoiseSet& set = options.noise_sets[k];
          header.noise_set = set.name;
          Recording recording;
          recording.header = header;
          recording.clean = sequence->frames;
          recording.noisy = ApplyNoise(set, recording.clean, options.sequence.fps,
                                       MixSeed(seed, 7919ull * (k + 1)));
          WriteRecording(out_dir / header.split / set.name / (job.id + kRecordingExtension),
                         recording);
          auto& [sum, count] = local[set.name];
          for (std::size_t i = 0; i < recording.clean.size();
               i += static_cast<std::size_t>(options.mpjpe_frame_stride)) {
            sum += MpjpeMm(model.Pose(recording.noisy[i].hand).keypoints,
                           model.Pose(recording.clean[i].hand).keypoints);
            ++count;
          }
        }
        nlohmann::json entry = {{"id", job.id},
                                {"object", object.id},
                                {"grasp", header.grasp},
                                {"side", std::string(SideName(sequence->side))},
                                {"num_frames", sequence->frames.size()},
                                {"touching_segments", sequence->num_touching_segments},
                                {"palm_contact", sequence->quality.palm_contact},
                                {"force_closure", sequence->quality.force_closure},
                                {"max_penetration_mm", sequence->max_penetration_mm},
                                {"object_in_hand_mm", 1000.0 * sequence->quality.object_in_hand_m},
                                {"self_penetration_mm",
                                 1000.0 * sequence->quality.self_penetration_m},
                                {"seed", seed}};
        const std::lock_guard<std::mutex> lock(mutex);
        sequence_entries[j] = std::move(entry);
        DatasetSummary::Split& split = summary.splits[header.split];
        ++split.num_sequences;
        split.num_frames += static_cast<std::int64_t>(sequence->frames.size());
        summary.num_recordings += static_cast<std::int64_t>(options.noise_sets.size());
        job_mpjpe[j] = std::move(local);
        job_grasps[j] = {job.id, object.id, sequence->grasp, sequence->hand_in_obj,
                         sequence->quality,
                         std::find(sequence->phases.begin(), sequence->phases.end(),
                                   Phase::kRegrasp) != sequence->phases.end()};
        ++done;
        if (progress) progress(done, static_cast<int>(jobs.size()));
      }
    } catch (const std::exception& e) {
      const std::lock_guard<std::mutex> lock(mutex);
      if (!failed) failure = e.what();
      failed = true;
    }
  };
  const int threads = options.num_threads > 0
                          ? options.num_threads
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (std::thread& thread : pool) thread.join();
  if (failed) throw std::runtime_error(failure);

  std::map<std::string, std::pair<double, std::int64_t>> mpjpe;
  for (const auto& local : job_mpjpe) {
    for (const auto& [name, value] : local) {
      mpjpe[name].first += value.first;
      mpjpe[name].second += value.second;
    }
  }
  for (const auto& [name, value] : mpjpe) {
    summary.raw_mpjpe_mm[name] = value.second > 0 ? value.first / value.second : 0.0;
  }
  for (std::size_t j = 0; j < jobs.size(); ++j) {
    summary.grasps[kSplitNames[jobs[j].split]].push_back(std::move(job_grasps[j]));
  }
  summary.elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  // The manifest.
  nlohmann::json objects = nlohmann::json::array();
  for (std::size_t t = 0; t < targets.size(); ++t) {
    const SynthObject& object = targets[t]->object();
    const Eigen::RowVector3f extent =
        object.mesh.vertices.colwise().maxCoeff() - object.mesh.vertices.colwise().minCoeff();
    objects.push_back({{"id", object.id},
                       {"family", object.family},
                       {"split", target_split[t]},
                       {"mesh", "objects/" + object.id + ".ply"},
                       {"num_vertices", object.mesh.num_vertices()},
                       {"num_faces", object.mesh.num_faces()},
                       {"extent_m", {extent.x(), extent.y(), extent.z()}}});
    summary.splits[target_split[t]].object_ids.push_back(object.id);
  }
  nlohmann::json split_json = nlohmann::json::object();
  for (int s = 0; s < 3; ++s) {
    nlohmann::json list = nlohmann::json::array();
    for (std::size_t j = 0; j < jobs.size(); ++j) {
      if (jobs[j].split == s) list.push_back(sequence_entries[j]);
    }
    const DatasetSummary::Split& split = summary.splits[kSplitNames[s]];
    split_json[kSplitNames[s]] = {{"families", splits[s]->families},
                                  {"objects", split.object_ids},
                                  {"num_sequences", split.num_sequences},
                                  {"num_frames", split.num_frames},
                                  {"sequences", list}};
  }
  nlohmann::json sets = nlohmann::json::array();
  for (const NoiseSet& set : options.noise_sets) {
    sets.push_back({{"name", set.name},
                    {"trans_sigma_m", set.trans_sigma_m},
                    {"articulation_sigma_rad", set.articulation_sigma_rad},
                    {"global_orient_sigma_rad", set.global_orient_sigma_rad},
                    {"drift_trans_sigma_m", set.drift_trans_sigma_m},
                    {"drift_articulation_sigma_rad", set.drift_articulation_sigma_rad},
                    {"drift_global_orient_sigma_rad", set.drift_global_orient_sigma_rad},
                    {"drift_time_constant_s", set.drift_time_constant_s},
                    {"burst_rate_hz", set.burst_rate_hz},
                    {"burst_duration_s", set.burst_duration_s},
                    {"burst_trans_sigma_m", set.burst_trans_sigma_m},
                    {"burst_articulation_sigma_rad", set.burst_articulation_sigma_rad},
                    {"dropout_rate_hz", set.dropout_rate_hz},
                    {"min_dropout_frames", set.min_dropout_frames},
                    {"max_dropout_frames", set.max_dropout_frames},
                    {"raw_mpjpe_mm", summary.raw_mpjpe_mm[set.name]}});
  }
  const nlohmann::json manifest = {
      {"format", "toch-synth-manifest"},
      {"version", 1},
      {"seed", options.seed},
      {"fps", options.sequence.fps},
      {"recording_version", kRecordingVersion},
      {"layout", "<split>/<noise set>/<sequence id>.tochrec; objects/<object id>.ply"},
      {"objects", objects},
      {"splits", split_json},
      {"noise_sets", sets},
      {"calibration",
       {{"method", "articulation sigma scaled to the paper's raw MPJPE (docs/DATA.md)"},
        {"r_low_target_mpjpe_mm", kRLowTargetMpjpeMm},
        {"r_high_target_mpjpe_mm", kRHighTargetMpjpeMm},
        {"r_low_sigma_rad", SigmaOf(options.noise_sets, "R-low")},
        {"r_high_sigma_rad", SigmaOf(options.noise_sets, "R-high")}}},
      {"counts", {{"recordings", summary.num_recordings}, {"objects", targets.size()}}}};
  std::ofstream out(out_dir / "manifest.json");
  out << manifest.dump(2) << "\n";
  if (!out) throw std::runtime_error((out_dir / "manifest.json").string() + ": write failed");
  WriteGraspReport(out_dir, summary.grasps);
  return summary;
}

std::vector<std::filesystem::path> RecordingsIn(const std::filesystem::path& dir, int max_count) {
  namespace fs = std::filesystem;
  std::vector<fs::path> out;
  if (!fs::is_directory(dir)) return out;
  for (const fs::directory_entry& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && e.path().extension() == kRecordingExtension) {
      out.push_back(e.path());
    }
  }
  std::sort(out.begin(), out.end());
  if (max_count > 0 && static_cast<int>(out.size()) > max_count) out.resize(max_count);
  return out;
}

}  // namespace toch::replay
