#include "toch/filter/field_dataset.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "field_trace.h"
#include "network_query.h"
#include "toch/core/mirror.h"
#include "toch/core/object_frame.h"
#include "toch/core/sampling.h"

namespace toch::filter {
namespace {

Status Positive(const char* name, double value) {
  if (std::isfinite(value) && value > 0.0) return Status::Ok();
  return ViolatedConstraint(std::string("FieldDatasetOptions::") + name, value, "> 0");
}

/// The hand's vertices and wrist in the object's frame.
struct HandInObject {
  Points3f vertices;
  Vec3f wrist;
};

/// The hand in the object's frame. A left hand is mirrored in x there, which makes it a right
/// hand (in the template's vertex order) against the mirrored object.
HandInObject PoseInObject(const HandModel& hand, const TrackedFrame& frame) {
  const PosedHand posed = hand.Pose(frame.hand);
  const ObjectFrame object_frame(frame.hand.side, frame.T_world_object);
  HandInObject out;
  out.vertices = object_frame.PointsToObject(posed.vertices);
  out.wrist = object_frame.PointsToObject(posed.keypoints.row(0).cast<float>()).row(0).transpose();
  return out;
}

/// A uniformly random rotation (a normalised Gaussian quaternion).
Eigen::Matrix3f RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<float> normal(0.0f, 1.0f);
  Eigen::Quaternionf q(normal(rng), normal(rng), normal(rng), normal(rng));
  q.normalize();
  return q.toRotationMatrix();
}

/// Scatters a sparse field into dense arrays of `n` points.
void Densify(const SparseField& sparse, int n, std::vector<float>& c, std::vector<float>& d,
             std::vector<float>& y) {
  c.assign(n, 0.0f);
  d.assign(n, 0.0f);
  y.assign(3 * static_cast<size_t>(n), 0.0f);
  for (size_t k = 0; k < sparse.index.size(); ++k) {
    const int i = sparse.index[k];
    c[i] = 1.0f;
    d[i] = sparse.d[k];
    for (int a = 0; a < 3; ++a) y[3 * i + a] = sparse.y[3 * k + a];
  }
}

}  // namespace

Status FieldDatasetOptions::Validate() const {
  for (const auto& [name, value] :
       {std::pair{"object_samples", static_cast<double>(object_samples)},
        std::pair{"max_distance", max_distance},
        std::pair{"max_wrist_distance", max_wrist_distance},
        std::pair{"window", static_cast<double>(window)},
        std::pair{"stride", static_cast<double>(stride)}}) {
    if (Status s = Positive(name, value); !s.ok()) return s;
  }
  if (stride > window) {
    return ViolatedConstraint("FieldDatasetOptions::stride", stride,
                              "<= window (" + std::to_string(window) + ")");
  }
  if (!std::isfinite(query_radius) || query_radius < 0.0) {
    return ViolatedConstraint("FieldDatasetOptions::query_radius", query_radius, "finite and >= 0");
  }
  return Status::Ok();
}

SparseField SparseField::FromField(const TochField& field) {
  SparseField sparse;
  for (int i = 0; i < field.size(); ++i) {
    if (!field.c[i]) continue;
    sparse.index.push_back(i);
    sparse.d.push_back(field.d(i));
    for (int a = 0; a < 3; ++a) sparse.y.push_back(field.y(i, a));
  }
  return sparse;
}

TochField SparseField::ToField(int num_points) const {
  TochField field;
  field.c.assign(num_points, 0);
  field.d = Eigen::VectorXf::Zero(num_points);
  field.y = Points3f::Zero(num_points, 3);
  for (size_t k = 0; k < index.size(); ++k) {
    const int i = index[k];
    if (i >= num_points) break;
    field.c[i] = 1;
    field.d(i) = d[k];
    field.y.row(i) << y[3 * k], y[3 * k + 1], y[3 * k + 2];
  }
  return field;
}

struct FieldDataset::Object {
  std::string id;
  Mesh mesh;
  SurfaceSamples samples;
  ObjectGeometry geometry;
  std::unique_ptr<FieldComputer> computer;
  std::unique_ptr<internal::QueryRegion> region;
  /// The index of this object mirrored in x (for left hands), or -1 until one is needed.
  int mirrored = -1;
};

FieldDataset::FieldDataset(const FieldDatasetOptions& options, const HandModel& hand)
    : options_(options), hand_(&hand), device_(std::make_unique<RayDevice>()) {
  if (Status s = options.Validate(); !s.ok()) throw std::invalid_argument(s.message());
}

FieldDataset::~FieldDataset() = default;
FieldDataset::FieldDataset(FieldDataset&&) noexcept = default;
FieldDataset& FieldDataset::operator=(FieldDataset&&) noexcept = default;

int FieldDataset::AddObject(const std::string& id, const Mesh& mesh) {
  auto object = std::make_unique<Object>();
  object->id = id;
  object->mesh = mesh;
  object->samples = SampleSurface(mesh, options_.object_samples, options_.sample_seed);
  object->geometry = ObjectGeometry::FromSamples(mesh, object->samples, options_.object_samples);
  FieldOptions field_options;
  field_options.max_distance = options_.max_distance;
  object->computer = std::make_unique<FieldComputer>(*device_, mesh, hand_->data().faces,
                                                     hand_->data().v_template, field_options);
  object->region =
      std::make_unique<internal::QueryRegion>(object->samples.points, options_.query_radius);
  objects_.push_back(std::move(object));
  return static_cast<int>(objects_.size()) - 1;
}

int FieldDataset::num_objects() const { return static_cast<int>(objects_.size()); }
const std::string& FieldDataset::object_id(int object) const { return objects_.at(object)->id; }
const Mesh& FieldDataset::object_mesh(int object) const { return objects_.at(object)->mesh; }
const SurfaceSamples& FieldDataset::object_samples(int object) const {
  return objects_.at(object)->samples;
}

int FieldDataset::num_frames() const {
  int n = 0;
  for (const FieldRun& run : runs_) n += static_cast<int>(run.frames.size());
  return n;
}

int FieldDataset::AddSequence(const TrackedSequence& sequence) {
  if (sequence.object < 0 || sequence.object >= num_objects()) {
    throw std::invalid_argument("FieldDataset: sequence '" + sequence.name + "' names object " +
                                std::to_string(sequence.object) + " of " +
                                std::to_string(num_objects()));
  }
  if (sequence.clean.size() != sequence.noisy.size()) {
    throw std::invalid_argument("FieldDataset: sequence '" + sequence.name + "' has " +
                                std::to_string(sequence.clean.size()) + " clean and " +
                                std::to_string(sequence.noisy.size()) + " noisy frames");
  }
  const bool left = !sequence.clean.empty() && sequence.clean[0].hand.side == Side::kLeft;
  for (size_t i = 0; i < sequence.clean.size(); ++i) {
    if ((sequence.clean[i].hand.side == Side::kLeft) != left ||
        (sequence.noisy[i].hand.side == Side::kLeft) != left) {
      throw std::invalid_argument("FieldDataset: sequence '" + sequence.name +
                                  "' changes hands at frame " + std::to_string(i));
    }
  }
  int object_index = sequence.object;
  if (left) {
    if (objects_[object_index]->mirrored < 0) {
      const Object& right = *objects_[object_index];
      const int mirrored = AddObject(right.id + "@mirrored", MirroredMesh(right.mesh));
      objects_[object_index]->mirrored = mirrored;
    }
    object_index = objects_[object_index]->mirrored;
  }
  Object& object = *objects_[object_index];
  const SurfaceSamples& s = object.samples;
  int kept = 0;
  FieldRun run;
  const auto close_run = [&] {
    if (run.frames.empty()) return;
    const int index = static_cast<int>(runs_.size());
    const int length = static_cast<int>(run.frames.size());
    if (length >= options_.window) {
      int start = 0;
      for (; start + options_.window <= length; start += options_.stride) {
        windows_.push_back({index, start});
      }
      if (start - options_.stride + options_.window < length) {
        windows_.push_back({index, length - options_.window});
      }
    }
    runs_.push_back(std::move(run));
    run = FieldRun();
  };
  for (size_t i = 0; i < sequence.clean.size(); ++i) {
    ++frames_seen_;
    const HandInObject clean = PoseInObject(*hand_, sequence.clean[i]);
    const bool near = object.computer->object_scene()
                          .Closest(clean.wrist, static_cast<float>(options_.max_wrist_distance))
                          .has_value();
    if (!near) {
      close_run();
      continue;
    }
    const HandInObject noisy = PoseInObject(*hand_, sequence.noisy[i]);
    const TochField noisy_field = object.computer->Compute(s.points, s.normals, noisy.vertices);
    const TochField clean_field = object.computer->Compute(s.points, s.normals, clean.vertices);
    if (run.frames.empty()) {
      run.name = sequence.name + "@" + std::to_string(i);
      run.object = object_index;
    }
    FieldPair pair;
    pair.noisy = SparseField::FromField(noisy_field);
    pair.clean = SparseField::FromField(clean_field);
    if (options_.query_radius > 0.0) pair.query_region = object.region->Mask(noisy_field.c);
    run.frames.push_back(std::move(pair));
    ++kept;
  }
  close_run();
  return kept;
}

FieldBatch FieldDataset::DrawBatch(const BatchOptions& options, const NetworkOptions& network,
                                   std::mt19937_64& rng) const {
  FieldBatch batch;
  batch.batch = options.batch_size;
  batch.frames = options_.window;
  batch.encoder_points = network.encoder_points;
  batch.query_points = network.query_points;
  const int T = batch.frames, E = batch.encoder_points, Q = batch.query_points;
  const size_t frames = static_cast<size_t>(batch.batch) * T;
  batch.encoder_inputs.assign(frames * E * kEncoderInputs, 0.0f);
  batch.query_geometry.assign(frames * Q * kQueryGeometry, 0.0f);
  batch.query_field.assign(frames * Q * kQueryField, 0.0f);
  batch.query_trace.assign(frames * Q * kQueryTrace, 0.0f);
  batch.query_valid.assign(frames * Q, 0.0f);
  batch.target_c.assign(frames * Q, 0.0f);
  batch.target_d.assign(frames * Q, 0.0f);
  batch.target_y.assign(frames * Q * 3, 0.0f);

  std::uniform_int_distribution<int> pick_window(0, num_windows() - 1);
  std::bernoulli_distribution reverse(options.time_reversal_probability);
  std::vector<float> nc, nd, ny, cc, cd, cy;
  for (int b = 0; b < batch.batch; ++b) {
    const Window& w = windows_[pick_window(rng)];
    const FieldRun& run = runs_[w.run];
    const Object& object = *objects_[run.object];
    const int n = object.samples.size();
    // The encoder's points, then a disjoint pool of queries.
    std::vector<int> order(n);
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    const Eigen::Matrix3f R =
        options.random_rotation ? RandomRotation(rng) : Eigen::Matrix3f::Identity();
    const bool reversed = reverse(rng);
    // Rotated, normalised geometry of every sample: xyz/r then the normal.
    const ObjectGeometry& g = object.geometry;
    Eigen::Matrix<float, Eigen::Dynamic, 6, Eigen::RowMajor> geometry(n, 6);
    geometry.leftCols<3>() =
        ((g.points.rowwise() - g.centre.transpose()) / g.radius) * R.transpose();
    geometry.rightCols<3>() = g.normals * R.transpose();
    const bool region = options_.query_radius > 0.0;
    // Each frame's queries first, so that the trace can see the whole window.
    std::vector<std::vector<int>> queries(T);
    std::vector<const FieldPair*> pairs(T);
    for (int t = 0; t < T; ++t) {
      pairs[t] = &run.frames[w.start + (reversed ? T - 1 - t : t)];
      if (region) {
        for (int k = E; k < n; ++k) {
          if (pairs[t]->query_region[order[k]]) queries[t].push_back(order[k]);
        }
        if (static_cast<int>(queries[t].size()) > Q) {
          std::shuffle(queries[t].begin(), queries[t].end(), rng);
          queries[t].resize(Q);
        }
      } else {
        queries[t].assign(order.begin() + E, order.begin() + std::min(n, E + Q));
      }
    }
    std::vector<std::vector<float>> trace;
    if (network.trace_decay > 0.0) {
      std::vector<TochField> inputs(T);
      for (int t = 0; t < T; ++t) inputs[t] = pairs[t]->noisy.ToField(n);
      trace = internal::WindowTrace(inputs, queries, static_cast<float>(network.trace_decay),
                                    network.variant == NetworkVariant::kOffline);
    }
    for (int t = 0; t < T; ++t) {
      const FieldPair& pair = *pairs[t];
      Densify(pair.noisy, n, nc, nd, ny);
      Densify(pair.clean, n, cc, cd, cy);
      const size_t frame = static_cast<size_t>(b) * T + t;
      float* enc = batch.encoder_inputs.data() + frame * E * kEncoderInputs;
      for (int e = 0; e < E; ++e) {
        const int i = order[e];
        float* x = enc + static_cast<size_t>(e) * kEncoderInputs;
        x[0] = geometry(i, 0);
        x[1] = geometry(i, 1);
        x[2] = geometry(i, 2);
        x[3] = nc[i];
        x[4] = ny[3 * i];
        x[5] = ny[3 * i + 1];
        x[6] = ny[3 * i + 2];
        x[7] = nd[i];
        x[8] = geometry(i, 3);
        x[9] = geometry(i, 4);
        x[10] = geometry(i, 5);
      }
      for (size_t q = 0; q < queries[t].size(); ++q) {
        const int i = queries[t][q];
        const size_t slot = frame * Q + q;
        for (int a = 0; a < kQueryGeometry; ++a) {
          batch.query_geometry[slot * kQueryGeometry + a] = geometry(i, a);
        }
        float* field = batch.query_field.data() + slot * kQueryField;
        field[0] = nc[i];
        field[1] = ny[3 * i];
        field[2] = ny[3 * i + 1];
        field[3] = ny[3 * i + 2];
        field[4] = nd[i];
        if (!trace.empty()) {
          std::copy_n(trace[t].data() + q * kQueryTrace, kQueryTrace,
                      batch.query_trace.data() + slot * kQueryTrace);
        }
        batch.query_valid[slot] = 1.0f;
        batch.target_c[slot] = cc[i];
        batch.target_d[slot] = cd[i];
        for (int a = 0; a < 3; ++a) batch.target_y[slot * 3 + a] = cy[3 * i + a];
      }
    }
  }
  return batch;
}

}  // namespace toch::filter
