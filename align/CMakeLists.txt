maorl_component(maorl_align maorl_core Eigen3::Eigen maorl_suitesparse)
