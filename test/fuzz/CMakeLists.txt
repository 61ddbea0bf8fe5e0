# Fuzz harnesses (test/fuzz/fuzz_<name>.cpp, each one LLVMFuzzerTestOneInput), their seed corpora
# (corpus/<name>/), the inputs of fixed findings (regressions/<name>/) and dictionaries
# (dict/<name>.dict). Included by the core-only build (RAVVEN_CORE_ONLY):
#   fuzz_replay_<name>  the harness with replay_main.cpp (any compiler), also the CTest test
#                  that runs it on the corpus and the regressions (`make sanitize`, under ASan + UBSan);
#   fuzz_<name>    with RAVVEN_FUZZ (clang): the libFuzzer binary that `make fuzz` runs.
file(GLOB RAVVEN_FUZZ_HARNESSES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
# The harnesses need the core and the back end only (not the sim and tools libraries, which the
# clang build then need not compile); image_load takes the tools' image_io.cpp itself.
set(RAVVEN_FUZZ_IMAGE_IO ${PROJECT_SOURCE_DIR}/src/tools/common/image_io.cpp)
function(ravven_fuzz_target target harness name)
  target_link_libraries(${target} ravven_tag_backend ${OpenCV_LIBS} pthread)
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src/tools
                             ${OpenCV_INCLUDE_DIRS})
  if(name STREQUAL "image_load")
    target_sources(${target} PRIVATE ${RAVVEN_FUZZ_IMAGE_IO})
  endif()
endfunction()
foreach(h ${RAVVEN_FUZZ_HARNESSES})
  get_filename_component(name ${h} NAME_WE)
  string(REGEX REPLACE "^fuzz_" "" name ${name})
  set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endif()
  add_executable(fuzz_replay_${name} ${h} ${CMAKE_CURRENT_SOURCE_DIR}/replay_main.cpp)
  ravven_fuzz_target(fuzz_replay_${name} ${h} ${name})
  add_test(NAME fuzz_replay_${name} COMMAND fuzz_replay_${name} ${inputs})
  if(RAVVEN_FUZZ)
    add_executable(fuzz_${name} ${h})
    ravven_fuzz_target(fuzz_${name} ${h} ${name})
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()

# The generator of the seed corpora (run by hand: make_seeds test/fuzz/corpus; not a test).
add_executable(make_seeds EXCLUDE_FROM_ALL ${CMAKE_CURRENT_SOURCE_DIR}/make_seeds.cpp)
target_link_libraries(make_seeds ravven_tag_tools pthread)
