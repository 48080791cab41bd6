# Per-target compiler settings. Flags are never set globally through CMAKE_CXX_FLAGS, so that no
# target changes the numerics of another.
function(toch_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
endfunction()

# Adds a library `toch_<name>` with the alias `toch::<name>`, its public headers under
# `<folder>/include`.
function(toch_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(toch_${name} ${ARG_SOURCES})
  add_library(toch::${name} ALIAS toch_${name})
  set_target_properties(toch_${name} PROPERTIES EXPORT_NAME ${name} POSITION_INDEPENDENT_CODE ON)
  target_include_directories(toch_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:include>)
  target_link_libraries(toch_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  toch_set_warnings(toch_${name})
  install(TARGETS toch_${name} EXPORT tochTargets ARCHIVE DESTINATION lib LIBRARY DESTINATION lib)
  install(DIRECTORY include/ DESTINATION include)
endfunction()
