#include "toch/core/hand_model.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

#include "toch/core/object_frame.h"
#include "toch/core/primitives.h"

namespace toch {
namespace {

constexpr int kTrials = 100;
constexpr double kExact = 1e-6;       // metres, float storage of the posed vertices
constexpr uint64_t kSeed = 20221023;  // fixed, so every run sees the same trials

/// A small model with every record: a sphere whose vertices are skinned to a chain of joints
/// along x, random shape and pose-corrective directions, joints regressed from nearby vertices.
HandModelData SyntheticModel(bool with_posedirs) {
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Mesh sphere = MakeSphere(0.05f, 12, 16);
  const Eigen::Index V = sphere.vertices.rows();
  HandModelData d;
  d.v_template = sphere.vertices;
  d.faces = sphere.faces;
  d.parents = {-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14};
  std::array<Eigen::Vector3d, kNumJoints> joints;
  for (int k = 0; k < kNumJoints; ++k) {
    joints[k] = Eigen::Vector3d(-0.04 + 0.005 * k, 0.002 * (k % 3), -0.001 * (k % 5));
  }
  d.weights = Eigen::MatrixXd::Zero(V, kNumJoints);
  for (Eigen::Index v = 0; v < V; ++v) {
    const Eigen::Vector3d p = d.v_template.row(v).cast<double>();
    double total = 0.0;
    for (int k = 0; k < kNumJoints; ++k) {
      d.weights(v, k) = 1.0 / (1e-4 + (p - joints[k]).squaredNorm());
      total += d.weights(v, k);
    }
    d.weights.row(v) /= total;
  }
  d.shapedirs = 1e-3 * Eigen::MatrixXd::NullaryExpr(3 * V, kNumBetas, [&] { return normal(rng); });
  d.joint_regressor = Eigen::MatrixXd::Zero(kNumJoints, V);
  d.tip_regressor = Eigen::MatrixXd::Zero(5, V);
  for (int k = 0; k < kNumJoints; ++k) {
    for (int j = 0; j < 4; ++j) d.joint_regressor(k, (7 * k + 13 * j) % V) = 0.25;
  }
  for (int t = 0; t < 5; ++t) d.tip_regressor(t, (31 * t + 5) % V) = 1.0;
  if (with_posedirs) {
    d.posedirs = 1e-3 * Eigen::MatrixXd::NullaryExpr(3 * V, 135, [&] { return normal(rng); });
  }
  return d;
}

HandParams RandomParams(std::mt19937_64& rng, double pose_sigma) {
  std::normal_distribution<double> normal(0.0, 1.0);
  HandParams p;
  for (double& x : p.pose) x = pose_sigma * normal(rng);
  for (double& x : p.betas) x = normal(rng);
  for (double& x : p.trans) x = 0.1 * normal(rng);
  return p;
}

/// A uniformly random rotation and a translation of about 30 cm.
Eigen::Isometry3d RandomRigid(std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng))
                   .normalized()
                   .toRotationMatrix();
  T.translation() = 0.3 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  return T;
}

TEST(HandModelTest, ZeroPoseAndShapeGiveTheTemplate) {
  for (bool posedirs : {false, true}) {
    const HandModel model(SyntheticModel(posedirs), "synthetic");
    const PosedHand posed = model.Pose(HandParams{});
    EXPECT_LE((posed.vertices - model.data().v_template).cwiseAbs().maxCoeff(), kExact);
  }
}

TEST(HandModelTest, GlobalOrientationRotatesEveryVertexAboutTheWrist) {
  const HandModel model(SyntheticModel(true), "synthetic");
  std::mt19937_64 rng(kSeed);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Eigen::Vector3d wrist = model.Pose(HandParams{}).keypoints.row(0);
  for (int trial = 0; trial < kTrials; ++trial) {
    HandParams p;
    const Eigen::Vector3d w(normal(rng), normal(rng), normal(rng));
    p.pose[0] = w.x(), p.pose[1] = w.y(), p.pose[2] = w.z();
    const Eigen::Matrix3d R = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
    const PosedHand posed = model.Pose(p);
    for (int v = 0; v < model.num_vertices(); ++v) {
      const Eigen::Vector3d rest = model.data().v_template.row(v).cast<double>();
      const Eigen::Vector3d want = R * (rest - wrist) + wrist;
      ASSERT_LE((posed.vertices.row(v).cast<double>().transpose() - want).norm(), kExact);
    }
  }
}

TEST(HandModelTest, TranslationIsAddedAfterSkinning) {
  const HandModel model(SyntheticModel(true), "synthetic");
  std::mt19937_64 rng(kSeed);
  HandParams p = RandomParams(rng, 0.5);
  const PosedHand base = model.Pose(p);
  p.trans = {0.1, -0.2, 0.3};
  HandParams q = p;
  q.trans = {0.0, 0.0, 0.0};
  const PosedHand moved = model.Pose(p), at_origin = model.Pose(q);
  const Eigen::RowVector3f t(0.1f, -0.2f, 0.3f);
  EXPECT_LE(((moved.vertices.rowwise() - t) - at_origin.vertices).cwiseAbs().maxCoeff(), kExact);
  EXPECT_GT((moved.vertices - base.vertices).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(HandModelTest, JointsFollowTheShape) {
  const HandModel model(SyntheticModel(false), "synthetic");
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kTrials; ++trial) {
    HandParams p;
    p.betas = RandomParams(rng, 0.0).betas;
    const Eigen::Index V = model.num_vertices();
    Eigen::VectorXd shaped = model.data().v_template.cast<double>().reshaped<Eigen::RowMajor>();
    shaped += model.data().shapedirs *
              Eigen::Map<const Eigen::Matrix<double, kNumBetas, 1>>(p.betas.data());
    const Eigen::MatrixXd want =
        model.data().joint_regressor * shaped.reshaped<Eigen::RowMajor>(V, 3);
    const PosedHand posed = model.Pose(p);
    ASSERT_LE((posed.keypoints.topRows<kNumJoints>() - want).cwiseAbs().maxCoeff(), kExact);
  }
}

TEST(HandModelTest, MirrorRoundTripIsExact) {
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kTrials; ++trial) {
    HandParams left = RandomParams(rng, 1.0);
    left.side = Side::kLeft;
    const HandParams right = Mirrored(left);
    EXPECT_EQ(right.side, Side::kRight);
    const HandParams back = Mirrored(right);
    EXPECT_EQ(back.side, Side::kLeft);
    EXPECT_EQ(back.pose, left.pose);
    EXPECT_EQ(back.betas, left.betas);
    EXPECT_EQ(back.trans, left.trans);
  }
}

TEST(HandModelTest, LeftHandIsTheMirroredRightHand) {
  const HandModel model(SyntheticModel(true), "synthetic");
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kTrials; ++trial) {
    HandParams left = RandomParams(rng, 0.5);
    left.side = Side::kLeft;
    const PosedHand l = model.Pose(left);
    const PosedHand r = model.Pose(Mirrored(left));
    Points3f mirrored = r.vertices;
    mirrored.col(0) = -mirrored.col(0);
    ASSERT_EQ(l.vertices, mirrored);
    const Mesh left_mesh = model.PosedMesh(left);
    const Mesh right_mesh = model.PosedMesh(Mirrored(left));
    ASSERT_EQ(left_mesh.faces.col(0), right_mesh.faces.col(0));
    ASSERT_EQ(left_mesh.faces.col(1), right_mesh.faces.col(2));
  }
}

TEST(HandModelTest, TransformedParamsPoseTheTransformedSurface) {
  const HandModel model(SyntheticModel(true), "synthetic");
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kTrials; ++trial) {
    HandParams p = RandomParams(rng, 0.5);
    p.side = trial % 2 ? Side::kLeft : Side::kRight;
    const Eigen::Isometry3d T = RandomRigid(rng);
    const Points3f original = model.Pose(p).vertices;
    const Points3f moved = model.Pose(model.Transformed(p, T)).vertices;
    for (int v = 0; v < model.num_vertices(); ++v) {
      const Eigen::Vector3d want = T * original.row(v).cast<double>().transpose();
      ASSERT_LE((moved.row(v).cast<double>().transpose() - want).norm(), 10 * kExact) << trial;
    }
  }
}

TEST(ObjectFrameTest, BothSidesGoIntoTheObjectsFrameAsRightHandsAndBackExactly) {
  const HandModel model(SyntheticModel(true), "synthetic");
  const Mesh box = MakeBox(Vec3f(0.03f, 0.02f, 0.01f));
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kTrials; ++trial) {
    HandParams p = RandomParams(rng, 0.5);
    p.side = trial % 2 ? Side::kLeft : Side::kRight;
    const ObjectFrame frame(p.side, RandomRigid(rng));
    EXPECT_EQ(frame.mirrored(), p.side == Side::kLeft);
    const HandParams in_object = frame.HandToObject(model, p);
    EXPECT_EQ(in_object.side, Side::kRight);
    // The posed hand in the object's frame is where its world vertices go.
    const Points3f posed = model.Pose(in_object).vertices;
    const Points3f moved = frame.PointsToObject(model.Pose(p).vertices);
    ASSERT_LE((posed - moved).cwiseAbs().maxCoeff(), 10 * kExact) << trial;
    const HandParams back = frame.HandToWorld(model, in_object);
    EXPECT_EQ(back.side, p.side);
    for (int i = 0; i < kNumPose; ++i) ASSERT_NEAR(back.pose[i], p.pose[i], 1e-9) << trial;
    for (int i = 0; i < 3; ++i) ASSERT_NEAR(back.trans[i], p.trans[i], 1e-9) << trial;
    const Mesh seen = frame.ObjectMesh(box);
    const Eigen::VectorXf x = box.vertices.col(0);
    EXPECT_EQ(Eigen::VectorXf(seen.vertices.col(0)), frame.mirrored() ? Eigen::VectorXf(-x) : x);
    EXPECT_EQ(seen.vertices.col(1), box.vertices.col(1));
    EXPECT_EQ(Eigen::VectorXi(seen.faces.col(1)),
              Eigen::VectorXi(frame.mirrored() ? box.faces.col(2) : box.faces.col(1)));
  }
}

TEST(HandModelTest, FileRoundTrip) {
  const HandModelData data = SyntheticModel(true);
  const auto path = std::filesystem::path(::testing::TempDir()) / "synthetic.tochhand";
  HandModelData with_text = data;
  with_text.source = "synthetic test model";
  with_text.license = "none";
  WriteHandModel(path, with_text);
  const HandModel read = HandModel::FromFile(path);
  EXPECT_EQ(read.data().faces, data.faces);
  EXPECT_EQ(read.data().parents, data.parents);
  EXPECT_EQ(read.data().source, "synthetic test model");
  EXPECT_LE((read.data().v_template - data.v_template).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_LE((read.data().posedirs - data.posedirs).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(HandModelTest, PcaRecordsRoundTripAndAreChecked) {
  HandModelData data = SyntheticModel(false);
  std::mt19937 rng(5);
  std::normal_distribution<double> normal(0.0, 0.3);
  data.hands_mean.resize(45);
  for (Eigen::Index i = 0; i < 45; ++i) data.hands_mean[i] = normal(rng);
  data.hands_components.resize(12, 45);
  for (Eigen::Index i = 0; i < data.hands_components.size(); ++i) {
    data.hands_components.data()[i] = normal(rng);
  }
  const auto path = std::filesystem::path(::testing::TempDir()) / "pca.tochhand";
  WriteHandModel(path, data);
  const HandModel read = HandModel::FromFile(path);
  ASSERT_EQ(read.data().hands_mean.size(), 45);
  ASSERT_EQ(read.data().hands_components.rows(), 12);
  EXPECT_LE((read.data().hands_mean - data.hands_mean).cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_LE((read.data().hands_components - data.hands_components).cwiseAbs().maxCoeff(), 1e-7);
  // Without them, a file reads back without them.
  WriteHandModel(path, SyntheticModel(false));
  EXPECT_EQ(HandModel::FromFile(path).data().hands_mean.size(), 0);
  EXPECT_EQ(HandModel::FromFile(path).data().hands_components.size(), 0);
  HandModelData short_mean = data;
  short_mean.hands_mean.conservativeResize(44);
  EXPECT_THROW(HandModel(short_mean, "mean"), HandModelError);
  HandModelData narrow = data;
  narrow.hands_components.conservativeResize(12, 44);
  EXPECT_THROW(HandModel(narrow, "components"), HandModelError);
}

TEST(HandModelTest, RestWristIsTheRegressedWristOfTheShapedTemplate) {
  const HandModel& model = HandModel::Default();
  HandParams params;
  for (int i = 0; i < kNumBetas; ++i) params.betas[i] = 0.3 * (i % 3) - 0.2;
  const PosedHand posed = model.Pose(params);  // Zero pose and trans: the wrist at J0(betas).
  const Eigen::Vector3d wrist = model.RestWrist(params.betas);
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(posed.keypoints(0, a), wrist[a], 1e-12);
}

std::vector<unsigned char> FileBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<unsigned char>((std::istreambuf_iterator<char>(in)),
                                    std::istreambuf_iterator<char>());
}

TEST(HandModelTest, MalformedFilesGiveErrorsNamingTheCause) {
  const auto path = std::filesystem::path(::testing::TempDir()) / "model.tochhand";
  WriteHandModel(path, SyntheticModel(false));
  const std::vector<unsigned char> good = FileBytes(path);
  auto expect_error = [](const std::vector<unsigned char>& bytes, const std::string& needle) {
    try {
      HandModel::FromBytes(bytes, "case.tochhand");
      ADD_FAILURE() << "no error for a file that should mention '" << needle << "'";
    } catch (const HandModelError& e) {
      EXPECT_NE(std::string(e.what()).find("case.tochhand"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  std::vector<unsigned char> bad_magic = good;
  bad_magic[0] = 'X';
  expect_error(bad_magic, "bad magic");
  std::vector<unsigned char> bad_version = good;
  bad_version[8] = 9;
  expect_error(bad_version, "version 9");
  for (size_t cut : {size_t{10}, good.size() / 2, good.size() - 1}) {
    expect_error(std::vector<unsigned char>(good.begin(), good.begin() + cut), "truncated");
  }
  HandModelData unnormalised = SyntheticModel(false);
  unnormalised.weights(3, 0) += 0.5;
  EXPECT_THROW(HandModel(unnormalised, "w"), HandModelError);
  HandModelData bad_parent = SyntheticModel(false);
  bad_parent.parents[5] = 9;
  EXPECT_THROW(HandModel(bad_parent, "p"), HandModelError);
  EXPECT_THROW(HandModel::FromFile("/nonexistent/model.tochhand"), HandModelError);
  HandModelData open_surface = SyntheticModel(false);
  open_surface.faces.conservativeResize(open_surface.faces.rows() - 1, 3);
  EXPECT_THROW(HandModel(open_surface, "open"), HandModelError);
  HandModelData inverted = SyntheticModel(false);
  inverted.faces.col(1).swap(inverted.faces.col(2));
  EXPECT_THROW(HandModel(inverted, "inverted"), HandModelError);
  HandModelData bad_regressor = SyntheticModel(false);
  bad_regressor.joint_regressor(2, 0) += 0.5;
  EXPECT_THROW(HandModel(bad_regressor, "regressor"), HandModelError);
}

/// A left model as MANO's left file is: its own template (a mirrored sphere, so the synthetic
/// geometry is a valid left surface) with shape and pose blend shapes, mean pose and PCA basis of
/// its own, not the mirrors of a right model's.
HandModelData SyntheticLeftModel() {
  HandModelData d = SyntheticModel(true);
  d.side = Side::kLeft;
  d.v_template.col(0) = -d.v_template.col(0);
  d.faces.col(1).swap(d.faces.col(2));
  std::mt19937_64 rng(kSeed + 1);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (Eigen::Index i = 0; i < d.shapedirs.size(); ++i) d.shapedirs.data()[i] = 1e-3 * normal(rng);
  for (Eigen::Index i = 0; i < d.posedirs.size(); ++i) d.posedirs.data()[i] = 1e-3 * normal(rng);
  d.hands_mean = Eigen::VectorXd::NullaryExpr(kNumPose - 3, [&] { return 0.2 * normal(rng); });
  d.hands_components = Eigen::MatrixXd::NullaryExpr(6, kNumPose - 3, [&] { return normal(rng); });
  return d;
}

struct DirectPose {
  Eigen::MatrixXd vertices;  // V x 3
  Eigen::Matrix<double, kNumJoints, 3> joints;
};

/// MANO's equations applied to `d` as they stand, whatever its side: no mirroring anywhere.
DirectPose PoseDirectly(const HandModelData& d, const HandParams& p) {
  const Eigen::Index V = d.v_template.rows();
  Eigen::MatrixXd shaped = d.v_template.cast<double>();
  for (Eigen::Index v = 0; v < V; ++v) {
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < kNumBetas; ++b) shaped(v, a) += d.shapedirs(3 * v + a, b) * p.betas[b];
    }
  }
  const Eigen::MatrixXd J = d.joint_regressor * shaped;
  std::array<Eigen::Matrix3d, kNumJoints> R;
  for (int k = 0; k < kNumJoints; ++k) {
    const Eigen::Vector3d w(p.pose[3 * k], p.pose[3 * k + 1], p.pose[3 * k + 2]);
    R[k] = w.norm() == 0.0 ? Eigen::Matrix3d::Identity()
                           : Eigen::AngleAxisd(w.norm(), w / w.norm()).toRotationMatrix();
  }
  for (Eigen::Index v = 0; v < V; ++v) {
    for (int a = 0; a < 3; ++a) {
      for (int k = 1; k < kNumJoints; ++k) {
        const Eigen::Matrix3d D = R[k] - Eigen::Matrix3d::Identity();
        for (int e = 0; e < 9; ++e) {
          shaped(v, a) += d.posedirs(3 * v + a, 9 * (k - 1) + e) * D(e / 3, e % 3);
        }
      }
    }
  }
  std::array<Eigen::Matrix4d, kNumJoints> G;
  for (int k = 0; k < kNumJoints; ++k) {
    Eigen::Matrix4d local = Eigen::Matrix4d::Identity();
    local.topLeftCorner<3, 3>() = R[k];
    const int parent = d.parents[k];
    local.topRightCorner<3, 1>() =
        (parent < 0 ? J.row(k) : Eigen::RowVector3d(J.row(k) - J.row(parent))).transpose();
    G[k] = parent < 0 ? local : Eigen::Matrix4d(G[parent] * local);
  }
  const Eigen::Vector3d trans(p.trans[0], p.trans[1], p.trans[2]);
  DirectPose out;
  out.vertices.resize(V, 3);
  for (Eigen::Index v = 0; v < V; ++v) {
    Eigen::Vector3d x = Eigen::Vector3d::Zero();
    for (int k = 0; k < kNumJoints; ++k) {
      const Eigen::Vector3d local = shaped.row(v).transpose() - J.row(k).transpose();
      x += d.weights(v, k) * (G[k].topLeftCorner<3, 3>() * local + G[k].topRightCorner<3, 1>());
    }
    out.vertices.row(v) = (x + trans).transpose();
  }
  for (int k = 0; k < kNumJoints; ++k) {
    out.joints.row(k) = (G[k].topRightCorner<3, 1>() + trans).transpose();
  }
  return out;
}

TEST(LeftModelTest, LeftHandsPoseByMANOsEquationsOnTheLeftArrays) {
  const HandModelData left = SyntheticLeftModel();
  const HandModel model(left, "left");
  EXPECT_EQ(model.native_side(), Side::kLeft);
  EXPECT_EQ(model.data().side, Side::kRight);
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kTrials; ++trial) {
    HandParams p = RandomParams(rng, 0.6);
    p.side = Side::kLeft;
    const PosedHand posed = model.Pose(p);
    const DirectPose want = PoseDirectly(left, p);
    ASSERT_LE((posed.vertices.cast<double>() - want.vertices).cwiseAbs().maxCoeff(), kExact)
        << trial;
    ASSERT_LE((posed.keypoints.topRows<kNumJoints>() - want.joints).cwiseAbs().maxCoeff(), 1e-9)
        << trial;
    const Eigen::MatrixXd tips = left.tip_regressor * posed.vertices.cast<double>();
    ASSERT_LE((posed.keypoints.bottomRows<5>() - tips).cwiseAbs().maxCoeff(), kExact) << trial;
    ASSERT_EQ(model.PosedMesh(p).faces, left.faces);
  }
  EXPECT_EQ(model.Template(Side::kLeft).vertices, left.v_template);
  EXPECT_EQ(model.Template(Side::kLeft).faces, left.faces);
}

TEST(LeftModelTest, RightHandsOnALeftModelAreTheMirroredLeftHands) {
  const HandModel model(SyntheticLeftModel(), "left");
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < kTrials; ++trial) {
    HandParams right = RandomParams(rng, 0.6);
    const Points3f mirrored = model.Pose(Mirrored(right)).vertices;
    const Points3f posed = model.Pose(right).vertices;
    ASSERT_EQ(posed.col(0), -mirrored.col(0));
    ASSERT_EQ(posed.rightCols<2>(), mirrored.rightCols<2>());
  }
}

TEST(LeftModelTest, MirroredDataIsAnExactInvolutionThatFlipsTheSide) {
  const HandModelData left = SyntheticLeftModel();
  const HandModelData right = Mirrored(left);
  EXPECT_EQ(right.side, Side::kRight);
  EXPECT_GT((right.posedirs - left.posedirs).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(right.weights, left.weights);
  EXPECT_EQ(right.joint_regressor, left.joint_regressor);
  EXPECT_EQ(right.tip_regressor, left.tip_regressor);
  // The PCA basis mirrors as axis-angle: (x, y, z) -> (x, -y, -z) per joint.
  EXPECT_EQ(right.hands_mean[3], left.hands_mean[3]);
  EXPECT_EQ(right.hands_mean[4], -left.hands_mean[4]);
  EXPECT_EQ(right.hands_components(2, 5), -left.hands_components(2, 5));
  const HandModelData back = Mirrored(right);
  EXPECT_EQ(back.side, Side::kLeft);
  EXPECT_EQ(back.v_template, left.v_template);
  EXPECT_EQ(back.faces, left.faces);
  EXPECT_EQ(back.shapedirs, left.shapedirs);
  EXPECT_EQ(back.posedirs, left.posedirs);
  EXPECT_EQ(back.hands_mean, left.hands_mean);
  EXPECT_EQ(back.hands_components, left.hands_components);
}

TEST(LeftModelTest, TransformedLeftParamsPoseTheTransformedLeftSurface) {
  const HandModel model(SyntheticLeftModel(), "left");
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < 20; ++trial) {
    HandParams p = RandomParams(rng, 0.5);
    p.side = Side::kLeft;
    const Eigen::Isometry3d T = RandomRigid(rng);
    const Points3f original = model.Pose(p).vertices;
    const Points3f moved = model.Pose(model.Transformed(p, T)).vertices;
    for (int v = 0; v < model.num_vertices(); ++v) {
      const Eigen::Vector3d want = T * original.row(v).cast<double>().transpose();
      ASSERT_LE((moved.row(v).cast<double>().transpose() - want).norm(), 10 * kExact) << trial;
    }
    // The rest wrist of a left hand is the right form's, mirrored.
    Eigen::Vector3d wrist = model.RestWrist(p.betas);
    wrist.x() = -wrist.x();
    HandParams rest;
    rest.side = Side::kLeft;
    rest.betas = p.betas;
    EXPECT_LE((PoseDirectly(SyntheticLeftModel(), rest).joints.row(0).transpose() - wrist).norm(),
              1e-12);
  }
}

TEST(LeftModelTest, SideRecordRoundTripsAndRightFilesHaveNone) {
  const HandModelData left = SyntheticLeftModel();
  const auto path = std::filesystem::path(::testing::TempDir()) / "left.tochhand";
  WriteHandModel(path, left);
  const HandModel read = HandModel::FromFile(path);
  EXPECT_EQ(read.native_side(), Side::kLeft);
  const HandModelData right_form = Mirrored(left);
  EXPECT_EQ(read.data().side, Side::kRight);
  EXPECT_EQ(read.data().v_template, right_form.v_template);
  EXPECT_EQ(read.data().faces, right_form.faces);
  EXPECT_LE((read.data().posedirs - right_form.posedirs).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LE((read.data().hands_mean - right_form.hands_mean).cwiseAbs().maxCoeff(), 1e-7);
  const std::string left_bytes = [&] {
    std::ifstream in(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }();
  EXPECT_NE(left_bytes.find("side"), std::string::npos);
  WriteHandModel(path, SyntheticModel(false));
  std::ifstream in(path, std::ios::binary);
  const std::string right_bytes((std::istreambuf_iterator<char>(in)),
                                std::istreambuf_iterator<char>());
  EXPECT_EQ(right_bytes.find("side"), std::string::npos);
  EXPECT_EQ(HandModel::FromFile(path).native_side(), Side::kRight);
}

TEST(LeftModelTest, ABadSideRecordIsRefusedWithItsValue) {
  const auto path = std::filesystem::path(::testing::TempDir()) / "side.tochhand";
  WriteHandModel(path, SyntheticLeftModel());
  std::ifstream in(path, std::ios::binary);
  std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
  // The first record is `side`: name length, "side", dtype, rank, reserved, one dimension, value.
  const size_t value_at = 16 + 4 + 4 + 4 + 4;
  ASSERT_EQ(std::string(bytes.begin() + 20, bytes.begin() + 24), "side");
  ASSERT_EQ(bytes[value_at], 1);
  bytes[value_at] = 7;
  try {
    HandModel::FromBytes(bytes, "case.tochhand");
    ADD_FAILURE() << "a side of 7 was accepted";
  } catch (const HandModelError& e) {
    EXPECT_NE(std::string(e.what()).find("case.tochhand: record side is 7, expected 0 (right) or "
                                         "1 (left)"),
              std::string::npos)
        << e.what();
  }
  HandModelData invalid = SyntheticLeftModel();
  invalid.side = static_cast<Side>(5);
  EXPECT_THROW(HandModel(invalid, "enum"), HandModelError);
}

TEST(DefaultHandTest, IsAClosedRightHandInMANOsConventions) {
  const HandModel& model = HandModel::Default();
  const Mesh templ = model.Template();
  EXPECT_TRUE(IsClosedAndOriented(templ));
  EXPECT_GT(SignedVolume(templ), 0.0);
  EXPECT_FALSE(model.data().license.empty());
  const PosedHand rest = model.Pose(HandParams{});
  EXPECT_LE((rest.vertices - model.data().v_template).cwiseAbs().maxCoeff(), kExact);
  // The wrist at the origin, the fingers along -x, the thumb on the +z side.
  EXPECT_LE(rest.keypoints.row(0).norm(), kExact);
  for (int tip = 16; tip < kNumKeypoints; ++tip) EXPECT_LT(rest.keypoints(tip, 0), -0.05);
  EXPECT_GT(rest.keypoints(16, 2), rest.keypoints(20, 2));  // thumb tip beyond the pinky's in z
}

TEST(DefaultHandTest, FlexionAboutZCurlsEveryFingerTowardsThePalm) {
  const HandModel& model = HandModel::Default();
  const PosedHand rest = model.Pose(HandParams{});
  // Joint 1 of index, middle, pinky, ring (MANO order) and their tips (keypoints 17, 18, 20, 19).
  const int first_joint[4] = {1, 4, 7, 10};
  const int tip[4] = {17, 18, 20, 19};
  for (int finger = 0; finger < 4; ++finger) {
    HandParams p;
    for (int j = 0; j < 3; ++j) p.pose[3 * (first_joint[finger] + j) + 2] = 0.6;
    const PosedHand bent = model.Pose(p);
    EXPECT_LT(bent.keypoints(tip[finger], 1), rest.keypoints(tip[finger], 1) - 0.03) << finger;
  }
}

TEST(DefaultHandTest, OverallSizeComponentScalesTheHand) {
  const HandModel& model = HandModel::Default();
  HandParams big;
  big.betas[0] = 1.0;
  const double rest_length = model.Pose(HandParams{}).keypoints.row(18).norm();
  const double big_length = model.Pose(big).keypoints.row(18).norm();
  EXPECT_GT(big_length, 1.03 * rest_length);
}

}  // namespace
}  // namespace toch
