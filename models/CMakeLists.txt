maorl_component(maorl_models maorl_core Eigen3::Eigen)
