set(TOCH_DEFAULT_HAND ${TOCH_DATA_DIR}/hand/webxr_right.tochhand)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/embedded_hand.cc
  COMMAND ${CMAKE_COMMAND} -DINPUT=${TOCH_DEFAULT_HAND}
          -DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/embedded_hand.cc
          -P ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
  DEPENDS ${TOCH_DEFAULT_HAND} ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
  COMMENT "Embedding the default hand model")

toch_add_library(core
  SOURCES
    src/hand_joints.cc
    src/hand_model.cc
    src/hand_model_io.cc
    src/hand_set.cc
    src/hand_params.cc
    src/keypoint_order.cc
    src/mano_forms.cc
    src/mesh.cc
    src/gltf_mesh.cc
    src/mesh_io.cc
    src/mesh_repair.cc
    src/object_frame.cc
    src/metrics.cc
    src/primitives.cc
    src/default_hand.cc
    src/field.cc
    src/raycast.cc
    src/sampling.cc
    src/template_map.cc
    ${CMAKE_CURRENT_BINARY_DIR}/embedded_hand.cc
  PUBLIC_DEPS
    Eigen3::Eigen
  PRIVATE_DEPS
    embree
    spdlog::spdlog
    TinyGLTF::TinyGLTF
)
target_include_directories(toch_core PRIVATE src)
