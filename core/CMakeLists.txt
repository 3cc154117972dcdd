maorl_component(maorl_core maorl_alloc)
target_include_directories(maorl_core SYSTEM PUBLIC ${XXHASH_INCLUDE_DIR} ${TOMLPP_INCLUDE_DIR})
target_link_libraries(maorl_core PRIVATE ${XXHASH_LIBRARY})
target_link_libraries(maorl_core PUBLIC Eigen3::Eigen)
