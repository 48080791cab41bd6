#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>

#include "toch/core/hand_model.h"

namespace toch {
namespace {

constexpr char kMagic[8] = {'T', 'O', 'C', 'H', 'H', 'A', 'N', 'D'};
constexpr uint32_t kVersion = 1;
constexpr int kMaxDims = 4;
/// The values of the `side` record.
constexpr int32_t kSideRight = 0;
constexpr int32_t kSideLeft = 1;

enum class DType : uint8_t { kFloat32 = 1, kInt32 = 2, kText = 3 };

struct Record {
  DType dtype;
  std::vector<uint32_t> dims;
  const unsigned char* data;
  size_t count;
};

/// A bounds-checked little-endian cursor over the file's bytes.
class Reader {
 public:
  Reader(const std::vector<unsigned char>& bytes, const std::string& origin)
      : bytes_(bytes), origin_(origin) {}

  const unsigned char* Take(size_t n, const std::string& what) {
    if (n > bytes_.size() - pos_) {
      throw HandModelError(origin_ + ": truncated file while reading " + what + " at byte " +
                           std::to_string(pos_));
    }
    const unsigned char* p = bytes_.data() + pos_;
    pos_ += n;
    return p;
  }
  template <typename T>
  T Read(const std::string& what) {
    T value;
    std::memcpy(&value, Take(sizeof(T), what), sizeof(T));
    return value;
  }
  bool AtEnd() const { return pos_ == bytes_.size(); }

 private:
  const std::vector<unsigned char>& bytes_;
  const std::string& origin_;
  size_t pos_ = 0;
};

std::map<std::string, Record> ParseRecords(const std::vector<unsigned char>& bytes,
                                           const std::string& origin) {
  static_assert(sizeof(float) == 4, "the format stores IEEE float32");
  Reader in(bytes, origin);
  if (std::memcmp(in.Take(sizeof(kMagic), "the magic"), kMagic, sizeof(kMagic)) != 0) {
    throw HandModelError(origin + ": not a .tochhand file (bad magic)");
  }
  const auto version = in.Read<uint32_t>("the version");
  if (version != kVersion) {
    throw HandModelError(origin + ": unsupported .tochhand version " + std::to_string(version) +
                         " (this build reads version 1)");
  }
  const auto num_records = in.Read<uint32_t>("the record count");
  std::map<std::string, Record> records;
  for (uint32_t r = 0; r < num_records; ++r) {
    const auto name_length = in.Read<uint32_t>("a record name length");
    const auto* name_bytes = in.Take(name_length, "a record name");
    std::string name(reinterpret_cast<const char*>(name_bytes), name_length);
    if (name.empty()) throw HandModelError(origin + ": a record has an empty name");
    if (records.count(name)) throw HandModelError(origin + ": record " + name + " appears twice");
    Record record;
    const auto dtype = in.Read<uint8_t>("the dtype of " + name);
    if (dtype < 1 || dtype > 3) {
      throw HandModelError(origin + ": record " + name + " has unknown dtype " +
                           std::to_string(dtype));
    }
    record.dtype = static_cast<DType>(dtype);
    const auto ndim = in.Read<uint8_t>("the rank of " + name);
    if (in.Read<uint16_t>("the reserved field of " + name) != 0) {
      throw HandModelError(origin + ": record " + name + " has a non-zero reserved field");
    }
    if (ndim < 1 || ndim > kMaxDims) {
      throw HandModelError(origin + ": record " + name + " has rank " + std::to_string(ndim));
    }
    record.count = 1;
    for (int i = 0; i < ndim; ++i) {
      record.dims.push_back(in.Read<uint32_t>("the shape of " + name));
      record.count *= record.dims.back();
    }
    const size_t element_size = record.dtype == DType::kText ? 1 : 4;
    if (record.count > bytes.size() / element_size) {
      throw HandModelError(origin + ": record " + name + " is larger than the file");
    }
    record.data = in.Take(record.count * element_size, "the data of " + name);
    records.emplace(std::move(name), std::move(record));
  }
  if (!in.AtEnd()) throw HandModelError(origin + ": trailing bytes after the last record");
  return records;
}

std::string ShapeString(const std::vector<uint32_t>& dims) {
  std::string s = "[";
  for (size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
  return s + "]";
}

class RecordSet {
 public:
  RecordSet(std::map<std::string, Record> records, const std::string& origin)
      : records_(std::move(records)), origin_(origin) {}

  bool Has(const std::string& name) const { return records_.count(name) != 0; }

  /// The record `name` with dtype `dtype` and rank `dims.size()`; a `0` in `dims` takes any size
  /// and is replaced by the size found.
  const Record& Get(const std::string& name, DType dtype, std::vector<uint32_t>& dims) const {
    const auto it = records_.find(name);
    if (it == records_.end()) throw HandModelError(origin_ + ": missing record " + name);
    const Record& r = it->second;
    bool ok = r.dtype == dtype && r.dims.size() == dims.size();
    for (size_t i = 0; ok && i < dims.size(); ++i) ok = dims[i] == 0 || dims[i] == r.dims[i];
    if (!ok) {
      throw HandModelError(origin_ + ": record " + name + " has dtype " +
                           std::to_string(static_cast<int>(r.dtype)) + " and shape " +
                           ShapeString(r.dims) + ", expected dtype " +
                           std::to_string(static_cast<int>(dtype)) + " and shape " +
                           ShapeString(dims) + " (0 = any)");
    }
    dims = r.dims;
    return r;
  }

  /// A float32 record as a `rows x cols` double matrix, the trailing dimensions flattened.
  Eigen::MatrixXd Floats(const std::string& name, std::vector<uint32_t> dims) const {
    const Record& r = Get(name, DType::kFloat32, dims);
    const size_t rows = dims[0];
    const size_t cols = r.count / std::max<size_t>(rows, 1);
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> m(rows, cols);
    std::memcpy(m.data(), r.data, r.count * sizeof(float));
    return m.cast<double>();
  }

  std::string Text(const std::string& name) const {
    if (!Has(name)) return {};
    std::vector<uint32_t> dims = {0};
    const Record& r = Get(name, DType::kText, dims);
    return std::string(reinterpret_cast<const char*>(r.data), r.count);
  }

  template <typename Matrix>
  Matrix Ints(const std::string& name, std::vector<uint32_t> dims) const {
    const Record& r = Get(name, DType::kInt32, dims);
    Matrix m(dims[0], r.count / std::max<uint32_t>(dims[0], 1));
    std::memcpy(m.data(), r.data, r.count * sizeof(int32_t));
    return m;
  }

 private:
  std::map<std::string, Record> records_;
  const std::string& origin_;
};

HandModelData Decode(const std::vector<unsigned char>& bytes, const std::string& origin) {
  const RecordSet set(ParseRecords(bytes, origin), origin);
  HandModelData d;
  if (set.Has("side")) {
    const int side = set.Ints<Eigen::Matrix<int, Eigen::Dynamic, 1>>("side", {1})[0];
    if (side != kSideRight && side != kSideLeft) {
      throw HandModelError(origin + ": record side is " + std::to_string(side) +
                           ", expected 0 (right) or 1 (left)");
    }
    d.side = side == kSideLeft ? Side::kLeft : Side::kRight;
  }
  const Eigen::MatrixXd v_template = set.Floats("v_template", {0, 3});
  const auto V = static_cast<uint32_t>(v_template.rows());
  d.v_template = v_template.cast<float>();
  d.faces = set.Ints<Faces>("faces", {0, 3});
  d.weights = set.Floats("weights", {V, kNumJoints});
  const auto parents = set.Ints<Eigen::Matrix<int, Eigen::Dynamic, 1>>("parents", {kNumJoints});
  std::copy(parents.data(), parents.data() + kNumJoints, d.parents.begin());
  // Stored [V, 3, 10] row-major is exactly the `3V x 10` matrix.
  d.shapedirs =
      set.Floats("shapedirs", {V, 3, kNumBetas}).reshaped<Eigen::RowMajor>(3 * V, kNumBetas);
  d.joint_regressor = set.Floats("joint_regressor", {kNumJoints, V});
  d.tip_regressor = set.Floats("tip_regressor", {5, V});
  if (set.Has("posedirs")) {
    d.posedirs = set.Floats("posedirs", {V, 3, 135}).reshaped<Eigen::RowMajor>(3 * V, 135);
  }
  if (set.Has("hands_mean")) d.hands_mean = set.Floats("hands_mean", {kNumPose - 3}).col(0);
  if (set.Has("hands_components")) {
    d.hands_components = set.Floats("hands_components", {0, kNumPose - 3});
  }
  d.source = set.Text("source");
  d.license = set.Text("license");
  return d;
}

void WriteHeader(std::ofstream& out, const std::string& name, DType dtype,
                 const std::vector<uint32_t>& dims) {
  const auto name_length = static_cast<uint32_t>(name.size());
  const auto dtype_byte = static_cast<uint8_t>(dtype);
  const auto ndim = static_cast<uint8_t>(dims.size());
  const uint16_t reserved = 0;
  out.write(reinterpret_cast<const char*>(&name_length), 4);
  out.write(name.data(), name_length);
  out.write(reinterpret_cast<const char*>(&dtype_byte), 1);
  out.write(reinterpret_cast<const char*>(&ndim), 1);
  out.write(reinterpret_cast<const char*>(&reserved), 2);
  for (uint32_t d : dims) out.write(reinterpret_cast<const char*>(&d), 4);
}

template <typename Derived>
void WriteFloats(std::ofstream& out, const std::string& name, const Eigen::MatrixBase<Derived>& m,
                 const std::vector<uint32_t>& dims) {
  WriteHeader(out, name, DType::kFloat32, dims);
  const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> f =
      m.template cast<float>();
  out.write(reinterpret_cast<const char*>(f.data()), static_cast<std::streamsize>(f.size() * 4));
}

}  // namespace

HandModel HandModel::FromBytes(const std::vector<unsigned char>& bytes, const std::string& origin) {
  return HandModel(Decode(bytes, origin), origin);
}

HandModel HandModel::FromFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw HandModelError(path.string() + ": cannot open the hand model file");
  const std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)),
                                         std::istreambuf_iterator<char>());
  return FromBytes(bytes, path.string());
}

void WriteHandModel(const std::filesystem::path& path, const HandModelData& d) {
  HandModel(d, path.string());  // Validates before anything is written.
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw HandModelError(path.string() + ": cannot open for writing");
  const auto V = static_cast<uint32_t>(d.v_template.rows());
  const bool left = d.side == Side::kLeft;
  const uint32_t num_records = 7 + (left ? 1 : 0) + (d.posedirs.size() ? 1 : 0) + (d.hands_mean.size() ? 1 : 0) +
                               (d.hands_components.size() ? 1 : 0) + (d.source.empty() ? 0 : 1) +
                               (d.license.empty() ? 0 : 1);
  out.write(kMagic, sizeof(kMagic));
  out.write(reinterpret_cast<const char*>(&kVersion), 4);
  out.write(reinterpret_cast<const char*>(&num_records), 4);
  if (left) {
    WriteHeader(out, "side", DType::kInt32, {1});
    out.write(reinterpret_cast<const char*>(&kSideLeft), 4);
  }
  WriteFloats(out, "v_template", d.v_template, {V, 3});
  WriteHeader(out, "faces", DType::kInt32, {static_cast<uint32_t>(d.faces.rows()), 3});
  out.write(reinterpret_cast<const char*>(d.faces.data()),
            static_cast<std::streamsize>(d.faces.size() * 4));
  WriteFloats(out, "weights", d.weights, {V, kNumJoints});
  WriteHeader(out, "parents", DType::kInt32, {kNumJoints});
  out.write(reinterpret_cast<const char*>(d.parents.data()), kNumJoints * 4);
  WriteFloats(out, "shapedirs", d.shapedirs, {V, 3, kNumBetas});
  WriteFloats(out, "joint_regressor", d.joint_regressor, {kNumJoints, V});
  WriteFloats(out, "tip_regressor", d.tip_regressor, {5, V});
  if (d.posedirs.size()) WriteFloats(out, "posedirs", d.posedirs, {V, 3, 135});
  if (d.hands_mean.size()) WriteFloats(out, "hands_mean", d.hands_mean.transpose(), {kNumPose - 3});
  if (d.hands_components.size()) {
    WriteFloats(out, "hands_components", d.hands_components,
                {static_cast<uint32_t>(d.hands_components.rows()), kNumPose - 3});
  }
  for (const auto& [name, text] : {std::pair{"source", &d.source}, {"license", &d.license}}) {
    if (text->empty()) continue;
    WriteHeader(out, name, DType::kText, {static_cast<uint32_t>(text->size())});
    out.write(text->data(), static_cast<std::streamsize>(text->size()));
  }
  if (!out) throw HandModelError(path.string() + ": write failed");
}

}  // namespace toch
