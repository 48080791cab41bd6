# Pictures drawn with OpenCV: a z-buffered rasteriser of meshes and markers, and chart helpers.
find_package(OpenCV REQUIRED COMPONENTS core imgproc)

toch_add_library(viz
  SOURCES
    src/camera.cc
    src/chart.cc
    src/grasp_sheet.cc
    src/grasp_view.cc
    src/render.cc
  PUBLIC_DEPS
    toch::core
    opencv_core
    opencv_imgproc
)
